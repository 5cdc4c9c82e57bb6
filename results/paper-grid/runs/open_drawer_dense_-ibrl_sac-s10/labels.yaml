task: open_drawer (dense)
method: ibrl_sac
seed: 10
complete: true
