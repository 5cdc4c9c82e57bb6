task: open_drawer (sparse)
method: ibrl ref=td3bc demos.path=demos/noisy
seed: 12
complete: true
