task: open_drawer (sparse)
method: ibrl_sac
seed: 12
complete: true
