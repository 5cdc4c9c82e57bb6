task: open_drawer (sparse)
method: ibrl ref=td3bc demos.path=demos/expert
seed: 10
complete: true
