task: open_drawer (sparse)
method: sac
seed: 12
complete: true
