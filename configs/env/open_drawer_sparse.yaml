# Open drawer with the paper's sparse reward (distance gain 2.0 -> 0); every other key as open_drawer.
# A config of its own so that a sweep can list it beside the other tasks: env=open_drawer,open_drawer_sparse
defaults:
  - open_drawer
  - _self_
reward: sparse
