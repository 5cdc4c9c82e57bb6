task: open_drawer (dense)
method: ibrl_sac
seed: 11
complete: true
