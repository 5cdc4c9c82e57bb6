task: bucket_loading (sparse)
method: ibrl
seed: 11
complete: true
