task: open_drawer (sparse)
method: drlr ref=bc demos.path=demos/expert
seed: 12
complete: true
