task: open_drawer (sparse)
method: drlr bootstrap_rule=none
seed: 10
complete: true
