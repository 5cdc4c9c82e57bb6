# CSV metrics plus a W&B run (online with an API key and network, else offline).
backends: [csv, wandb]      # any of csv, tensorboard, wandb
wandb:
  mode: auto                # auto | online | offline | disabled
  project: drlr             # W&B project
  entity: null              # W&B entity (team or user); null = your default
  group: null               # W&B run group
  tags: []                  # W&B run tags
