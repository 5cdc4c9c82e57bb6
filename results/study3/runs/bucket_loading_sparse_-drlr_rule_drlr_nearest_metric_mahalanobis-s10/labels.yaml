task: bucket_loading (sparse)
method: drlr rule=drlr_nearest metric=mahalanobis
seed: 10
complete: true
