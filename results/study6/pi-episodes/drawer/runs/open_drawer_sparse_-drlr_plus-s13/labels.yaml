task: open_drawer (sparse)
method: drlr_plus
seed: 13
complete: true
