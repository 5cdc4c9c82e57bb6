task: open_drawer (sparse)
method: drlr_plus
seed: 12
complete: true
