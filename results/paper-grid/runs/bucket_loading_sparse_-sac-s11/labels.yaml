task: bucket_loading (sparse)
method: sac
seed: 11
complete: true
