task: open_drawer (sparse)
method: drlr rule=drlr_nearest metric=euclidean
seed: 12
complete: true
