task: bucket_loading (sparse)
method: ibrl_sac
seed: 11
complete: true
