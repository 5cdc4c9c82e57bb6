- task: open_drawer (sparse)
  method: ibrl ref=td3bc demos.path=demos/expert
  seed: 12
  frames_left: 24000
  source: sweeps/study2-ibrl/12-td3bc-demos_expert
  cost:
  - 5
  - 5
- task: open_drawer (sparse)
  method: ibrl ref=td3bc demos.path=demos/mixed50
  seed: 12
  frames_left: 30000
  source: sweeps/study2-ibrl/12-td3bc-demos_mixed50
  cost:
  - 5
  - 5
- task: open_drawer (sparse)
  method: ibrl ref=bc demos.path=demos/expert
  seed: 12
  frames_left: 30000
  source: sweeps/study2-ibrl/12-bc-demos_expert
  cost:
  - 5
  - 5
- task: open_drawer (sparse)
  method: ibrl ref=bc demos.path=demos/mixed50
  seed: 12
  frames_left: 30000
  source: sweeps/study2-ibrl/12-bc-demos_mixed50
  cost:
  - 5
  - 5
- task: open_drawer (sparse)
  method: ibrl ref=td3bc demos.path=demos/noisy
  seed: 10
  frames_left: 30000
  source: sweeps/study2-ibrl/10-td3bc-demos_noisy
  cost:
  - 5
  - 5
- task: open_drawer (sparse)
  method: ibrl ref=td3bc demos.path=demos/noisy
  seed: 11
  frames_left: 30000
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
