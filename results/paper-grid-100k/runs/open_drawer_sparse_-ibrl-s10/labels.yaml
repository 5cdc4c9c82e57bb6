task: open_drawer (sparse)
method: ibrl
seed: 10
complete: true
