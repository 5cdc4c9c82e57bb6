task: open_drawer (sparse)
method: drlr_plus
seed: 10
complete: true
