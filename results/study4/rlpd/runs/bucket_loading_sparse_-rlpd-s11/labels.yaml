task: bucket_loading (sparse)
method: rlpd
seed: 11
complete: true
