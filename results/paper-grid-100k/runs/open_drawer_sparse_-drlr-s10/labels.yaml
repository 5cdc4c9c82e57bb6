task: open_drawer (sparse)
method: drlr
seed: 10
complete: true
