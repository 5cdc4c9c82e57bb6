task: open_drawer (sparse)
method: drlr obs_norm=demo pretrain_steps=3000 critic_warmup_steps=2000 bc_weight=1.0
  bc_filter=none q_normalize=2.5
seed: 10
complete: true
