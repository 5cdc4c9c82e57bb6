task: open_drawer (dense)
method: ibrl
seed: 11
complete: true
