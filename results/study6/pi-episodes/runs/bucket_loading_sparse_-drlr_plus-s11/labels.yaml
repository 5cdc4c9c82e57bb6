task: bucket_loading (sparse)
method: drlr_plus
seed: 11
complete: true
