task: open_drawer (sparse)
method: drlr ref=td3bc demos.path=demos/expert
seed: 12
complete: true
