task: bucket_loading (sparse)
method: rlpd
seed: 10
complete: true
