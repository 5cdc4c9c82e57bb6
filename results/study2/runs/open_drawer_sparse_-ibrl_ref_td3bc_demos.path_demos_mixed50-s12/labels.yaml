task: open_drawer (sparse)
method: ibrl ref=td3bc demos.path=demos/mixed50
seed: 12
complete: true
