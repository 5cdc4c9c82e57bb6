task: open_drawer (sparse)
method: drlr_plus (sparse-reward demos)
seed: 14
complete: true
