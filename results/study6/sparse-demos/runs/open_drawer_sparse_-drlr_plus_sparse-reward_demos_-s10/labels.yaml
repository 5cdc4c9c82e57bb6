task: open_drawer (sparse)
method: drlr_plus (sparse-reward demos)
seed: 10
complete: true
