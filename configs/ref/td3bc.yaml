# TD3+BC reference policy mu (Fujimoto & Gu 2021): offline RL on the demo transitions, actor loss
# -lambda Q(s, mu(s)) + (mu(s) - a)^2 with lambda = alpha / mean|Q|.
#
# It needs many steps: its critic learns the drawer's values slowly (the authors' drawer references
# trained 50,000-87,500 steps, their mean Q still rising at 50,000). On the sparse drawer with the
# "50 % demo" set (half random actions, results/study2), seed 10, 10 episodes alone: 0.90 success
# at 50,000 steps (about 13 minutes on one core), 0.00 at 5,000, where BC scores 0.10. With
# near-deterministic demos (the shipped noisy ones) it failed at both (0.00; BC 1.00): the critic
# has one action per state and its action gradient offsets mu's actions (results/study2).
kind: td3bc                # bc | td3bc
steps: 50000               # critic gradient steps (the actor's: steps / actor_update_interval)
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
