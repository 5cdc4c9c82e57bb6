task: bucket_loading (sparse)
method: ibrl
seed: 10
complete: true
