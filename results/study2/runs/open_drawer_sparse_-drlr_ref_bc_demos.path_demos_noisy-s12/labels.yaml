task: open_drawer (sparse)
method: drlr ref=bc demos.path=demos/noisy
seed: 12
complete: true
