task: open_drawer (sparse)
method: drlr_plus (dense-reward demos)
seed: 12
complete: true
