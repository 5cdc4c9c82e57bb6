task: open_drawer (sparse)
method: drlr ref=bc demos.path=demos/mixed50
seed: 12
complete: true
