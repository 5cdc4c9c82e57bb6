task: bucket_loading (sparse)
method: drlr_plus
seed: 10
complete: true
