task: open_drawer (dense)
method: drlr
seed: 12
complete: true
