task: open_drawer (dense)
method: sac
seed: 11
complete: true
