task: bucket_loading (sparse)
method: ibrl
seed: 12
complete: true
