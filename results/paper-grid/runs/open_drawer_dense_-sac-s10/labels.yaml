task: open_drawer (dense)
method: sac
seed: 10
complete: true
