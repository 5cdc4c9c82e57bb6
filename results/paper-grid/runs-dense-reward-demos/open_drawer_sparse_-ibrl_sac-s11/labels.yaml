task: open_drawer (sparse)
method: ibrl_sac
seed: 11
complete: true
