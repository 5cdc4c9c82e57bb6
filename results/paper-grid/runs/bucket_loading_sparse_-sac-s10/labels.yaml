task: bucket_loading (sparse)
method: sac
seed: 10
complete: true
