- task: open_drawer (sparse)
  method: ibrl ref=td3bc demos.path=demos/noisy
  seed: 12
  frames_left: 18000
  source: sweeps/study2-ibrl/12-td3bc-demos_noisy
  cost:
  - 5
  - 5
