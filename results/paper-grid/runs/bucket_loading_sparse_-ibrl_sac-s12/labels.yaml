task: bucket_loading (sparse)
method: ibrl_sac
seed: 12
complete: true
