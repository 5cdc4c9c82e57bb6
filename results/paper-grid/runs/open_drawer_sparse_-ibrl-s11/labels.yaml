task: open_drawer (sparse)
method: ibrl
seed: 11
complete: true
