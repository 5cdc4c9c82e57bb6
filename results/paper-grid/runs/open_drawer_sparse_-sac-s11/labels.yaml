task: open_drawer (sparse)
method: sac
seed: 11
complete: true
