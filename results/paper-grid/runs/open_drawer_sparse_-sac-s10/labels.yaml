task: open_drawer (sparse)
method: sac
seed: 10
complete: true
