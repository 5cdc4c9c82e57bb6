task: open_drawer (sparse)
method: drlr ref=bc demos.path=demos/expert
seed: 11
complete: true
