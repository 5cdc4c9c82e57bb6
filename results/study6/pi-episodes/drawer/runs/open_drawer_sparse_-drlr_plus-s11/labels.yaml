task: open_drawer (sparse)
method: drlr_plus
seed: 11
complete: true
