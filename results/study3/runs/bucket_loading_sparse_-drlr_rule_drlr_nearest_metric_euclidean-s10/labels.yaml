task: bucket_loading (sparse)
method: drlr rule=drlr_nearest metric=euclidean
seed: 10
complete: true
