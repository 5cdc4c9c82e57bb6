task: open_drawer (dense)
method: drlr
seed: 10
complete: true
