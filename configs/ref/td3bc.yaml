# TD3+BC reference policy mu (Fujimoto & Gu 2021): offline RL on the demo transitions, actor loss
# -lambda Q(s, mu(s)) + (mu(s) - a)^2 with lambda = alpha / mean|Q|; robust to degraded demos.
kind: td3bc                # bc | td3bc
steps: 5000                # critic gradient steps
lr: 3.0e-4                 # Adam learning rate (actor and critic)
batch_size: 256            # demo transitions per step (all of them when fewer)
weight_decay: 0.0          # decoupled weight decay (AdamW); 0 = Adam
normalize_obs: true        # standardise observations with the demo mean / std (actor and critic)
val_episodes: 0            # hold out this many whole demo episodes (not trained on; no early stopping for TD3+BC)
ensemble: 1                # members trained independently; mu = their mean
alpha: 2.5                 # TD3+BC's alpha (2.5 as published; 0 would be plain BC)
gamma: 0.99                # discount factor of the critic
tau: 0.005                 # target soft-update rate
policy_noise: 0.2          # target-policy smoothing noise std
noise_clip: 0.5            # smoothing noise clip
actor_update_interval: 2   # actor (and targets) updated every k critic steps
net:                       # deterministic tanh policy
  hidden: [256, 256]
  activation: ReLU
critic_net:                # Q network of the twin critics
  hidden: [256, 256]
  activation: ReLU
