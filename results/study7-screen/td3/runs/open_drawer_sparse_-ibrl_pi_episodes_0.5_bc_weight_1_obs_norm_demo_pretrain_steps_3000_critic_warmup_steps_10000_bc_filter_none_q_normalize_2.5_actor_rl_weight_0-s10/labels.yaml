task: open_drawer (sparse)
method: ibrl pi_episodes=0.5 bc_weight=1 obs_norm=demo pretrain_steps=3000 critic_warmup_steps=10000
  bc_filter=none q_normalize=2.5 actor_rl_weight=0
seed: 10
complete: true
