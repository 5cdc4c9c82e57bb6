task: bucket_loading (sparse)
method: drlr
seed: 10
complete: true
