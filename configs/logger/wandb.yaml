# CSV metrics and a W&B run that must be online (fails without an API key).
backends: [csv, wandb]      # any of csv, tensorboard, wandb
wandb:
  mode: online              # auto | online | offline | disabled
  project: drlr             # W&B project
  entity: null              # W&B entity
  group: null               # W&B run group
  tags: []                  # W&B run tags
