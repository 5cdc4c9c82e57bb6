- task: open_drawer (sparse)
  method: ibrl ref=td3bc demos.path=demos/noisy
  seed: 10
  frames_left: 21000
  source: sweeps/study2-ibrl/10-td3bc-demos_noisy
  cost:
  - 5
  - 5
- task: open_drawer (sparse)
  method: ibrl ref=td3bc demos.path=demos/noisy
  seed: 11
  frames_left: 27000
  source: sweeps/study2-ibrl/11-td3bc-demos_noisy
  cost:
  - 5
  - 5
- task: open_drawer (sparse)
  method: ibrl ref=td3bc demos.path=demos/noisy
  seed: 12
  frames_left: 30000
  source: sweeps/study2-ibrl/12-td3bc-demos_noisy
  cost:
  - 5
  - 5
