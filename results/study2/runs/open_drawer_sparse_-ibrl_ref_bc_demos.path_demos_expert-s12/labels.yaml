task: open_drawer (sparse)
method: ibrl ref=bc demos.path=demos/expert
seed: 12
complete: true
