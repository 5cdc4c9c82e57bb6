task: open_drawer (dense)
method: sac
seed: 12
complete: true
