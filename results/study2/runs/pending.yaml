- task: open_drawer (sparse)
  method: drlr ref=td3bc demos.path=demos/mixed50
  seed: 11
  frames_left: 30000
  source: sweeps/study2-drlr/11-td3bc-demos_mixed50
  cost:
  - 1
  - 2
- task: open_drawer (sparse)
  method: drlr ref=bc demos.path=demos/expert
  seed: 11
  frames_left: 18000
  source: sweeps/study2-drlr/11-bc-demos_expert
  cost:
  - 1
  - 2
- task: open_drawer (sparse)
  method: drlr ref=bc demos.path=demos/noisy
  seed: 11
  frames_left: 30000
  source: sweeps/study2-drlr/11-bc-demos_noisy
  cost:
  - 1
  - 2
- task: open_drawer (sparse)
  method: drlr ref=bc demos.path=demos/mixed50
  seed: 11
  frames_left: 30000
  source: sweeps/study2-drlr/11-bc-demos_mixed50
  cost:
  - 1
  - 2
- task: open_drawer (sparse)
  method: drlr ref=td3bc demos.path=demos/expert
  seed: 12
  frames_left: 30000
  source: sweeps/study2-drlr/12-td3bc-demos_expert
  cost:
  - 1
  - 2
- task: open_drawer (sparse)
  method: drlr ref=td3bc demos.path=demos/noisy
  seed: 12
  frames_left: 30000
  source: sweeps/study2-drlr/12-td3bc-demos_noisy
  cost:
  - 1
  - 2
- task: open_drawer (sparse)
  method: drlr ref=td3bc demos.path=demos/mixed50
  seed: 12
  frames_left: 30000
  source: sweeps/study2-drlr/12-td3bc-demos_mixed50
  cost:
  - 1
  - 2
- task: open_drawer (sparse)
  method: drlr ref=bc demos.path=demos/expert
  seed: 12
  frames_left: 30000
  source: sweeps/study2-drlr/12-bc-demos_expert
  cost:
  - 1
  - 2
- task: open_drawer (sparse)
  method: drlr ref=bc demos.path=demos/noisy
  seed: 12
  frames_left: 30000
  source: sweeps/study2-drlr/12-bc-demos_noisy
  cost:
  - 1
  - 2
- task: open_drawer (sparse)
  method: drlr ref=bc demos.path=demos/mixed50
  seed: 12
  frames_left: 30000
  source: sweeps/study2-drlr/12-bc-demos_mixed50
  cost:
  - 1
  - 2
