task: open_drawer (sparse)
method: ibrl ref=bc demos.path=demos/expert
seed: 11
complete: true
