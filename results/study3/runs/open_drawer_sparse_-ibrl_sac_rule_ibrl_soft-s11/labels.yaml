task: open_drawer (sparse)
method: ibrl_sac rule=ibrl_soft
seed: 11
complete: true
