task: open_drawer (sparse)
method: drlr bootstrap_rule=none
seed: 11
complete: true
