# CSV metrics and TensorBoard event files (<run_dir>/tensorboard/).
backends: [csv, tensorboard] # any of csv, tensorboard, wandb
wandb:
  mode: disabled            # auto | online | offline | disabled
  project: drlr             # W&B project
  entity: null              # W&B entity
  group: null               # W&B run group
  tags: []                  # W&B run tags
