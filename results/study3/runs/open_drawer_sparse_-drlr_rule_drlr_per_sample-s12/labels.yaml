task: open_drawer (sparse)
method: drlr rule=drlr_per_sample
seed: 12
complete: true
