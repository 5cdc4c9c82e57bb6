- task: open_drawer (sparse)
  method: drlr bootstrap_rule=none
  seed: 12
  frames_left: 15000
  source: /work/grid/screen/bootstrap-none/12
  cost:
  - 1
  - 2
