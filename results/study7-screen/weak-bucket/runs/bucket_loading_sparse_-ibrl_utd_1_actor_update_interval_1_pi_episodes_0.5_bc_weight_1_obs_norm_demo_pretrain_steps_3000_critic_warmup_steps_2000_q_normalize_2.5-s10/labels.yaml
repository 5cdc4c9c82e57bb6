task: bucket_loading (sparse)
method: ibrl utd=1 actor_update_interval=1 pi_episodes=0.5 bc_weight=1 obs_norm=demo
  pretrain_steps=3000 critic_warmup_steps=2000 q_normalize=2.5
seed: 10
complete: true
