task: bucket_loading (sparse)
method: drlr_plus
seed: 12
complete: true
