task: bucket_loading (sparse)
method: drlr rule=drlr_per_sample
seed: 10
complete: true
