task: open_drawer (sparse)
method: drlr
seed: 11
complete: true
