task: open_drawer (dense)
method: ibrl
seed: 10
complete: true
