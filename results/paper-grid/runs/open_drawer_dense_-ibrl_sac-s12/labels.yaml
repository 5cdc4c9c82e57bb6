task: open_drawer (dense)
method: ibrl_sac
seed: 12
complete: true
