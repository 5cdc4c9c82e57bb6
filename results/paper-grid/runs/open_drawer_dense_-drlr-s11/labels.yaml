task: open_drawer (dense)
method: drlr
seed: 11
complete: true
