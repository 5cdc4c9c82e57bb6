task: open_drawer (sparse)
method: drlr_plus (sparse-reward demos)
seed: 11
complete: true
