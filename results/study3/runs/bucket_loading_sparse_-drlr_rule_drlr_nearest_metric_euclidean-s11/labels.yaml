task: bucket_loading (sparse)
method: drlr rule=drlr_nearest metric=euclidean
seed: 11
complete: true
