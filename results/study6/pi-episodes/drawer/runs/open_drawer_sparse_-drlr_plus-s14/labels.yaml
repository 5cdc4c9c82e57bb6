task: open_drawer (sparse)
method: drlr_plus
seed: 14
complete: true
