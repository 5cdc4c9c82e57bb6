task: bucket_loading (sparse)
method: drlr
seed: 11
complete: true
