# CSV metrics only (<run_dir>/metrics/scalars/<metric>.csv).
backends: [csv]             # any of csv, tensorboard, wandb
wandb:
  mode: disabled            # auto | online | offline | disabled
  project: drlr             # W&B project
  entity: null              # W&B entity
  group: null               # W&B run group
  tags: []                  # W&B run tags
