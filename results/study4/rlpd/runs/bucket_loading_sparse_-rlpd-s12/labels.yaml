task: bucket_loading (sparse)
method: rlpd
seed: 12
complete: true
