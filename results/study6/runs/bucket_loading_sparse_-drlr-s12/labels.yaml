task: bucket_loading (sparse)
method: drlr
seed: 12
complete: true
