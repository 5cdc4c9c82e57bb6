task: open_drawer (sparse)
method: drlr ref=td3bc demos.path=demos/mixed50
seed: 11
complete: true
