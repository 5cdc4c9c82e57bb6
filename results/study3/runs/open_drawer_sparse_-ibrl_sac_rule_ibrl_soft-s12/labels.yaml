task: open_drawer (sparse)
method: ibrl_sac rule=ibrl_soft
seed: 12
complete: true
