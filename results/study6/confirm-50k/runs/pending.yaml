- task: bucket_loading (sparse)
  method: drlr obs_norm=demo pretrain_steps=3000 critic_warmup_steps=2000 bc_weight=1.0
    bc_filter=none q_normalize=2.5
  seed: 13
  frames_left: 50000
  source: sweeps/study6-confirm/bucket_loading-13
  cost:
  - 1
  - 2
- task: bucket_loading (sparse)
  method: drlr obs_norm=demo pretrain_steps=3000 critic_warmup_steps=2000 bc_weight=1.0
    bc_filter=none q_normalize=2.5
  seed: 14
  frames_left: 50000
  source: sweeps/study6-confirm/bucket_loading-14
  cost:
  - 1
  - 2
