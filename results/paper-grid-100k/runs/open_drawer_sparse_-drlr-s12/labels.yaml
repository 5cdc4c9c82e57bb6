task: open_drawer (sparse)
method: drlr
seed: 12
complete: true
