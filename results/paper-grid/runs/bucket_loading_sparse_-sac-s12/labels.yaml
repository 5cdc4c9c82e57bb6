task: bucket_loading (sparse)
method: sac
seed: 12
complete: true
