task: open_drawer (dense)
method: ibrl
seed: 12
complete: true
