task: open_drawer (sparse)
method: drlr rule=drlr_nearest metric=mahalanobis
seed: 12
complete: true
