task: bucket_loading (sparse)
method: ibrl_sac
seed: 10
complete: true
