task: open_drawer (sparse)
method: ibrl_sac
seed: 10
complete: true
