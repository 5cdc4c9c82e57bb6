task: open_drawer (sparse)
method: drlr rule=drlr_per_sample
seed: 11
complete: true
