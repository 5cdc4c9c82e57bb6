task: open_drawer (sparse)
method: ibrl
seed: 12
complete: true
