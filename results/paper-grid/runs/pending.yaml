- task: open_drawer (dense)
  method: ibrl
  seed: 11
  frames_left: 30000
  source: /work/grid/paper-grid-plan/open_drawer-ibrl-11
  cost:
  - 5
  - 5
- task: open_drawer (dense)
  method: ibrl
  seed: 12
  frames_left: 30000
  source: /work/grid/paper-grid-plan/open_drawer-ibrl-12
  cost:
  - 5
  - 5
