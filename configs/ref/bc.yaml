# Behaviour cloning reference policy mu: min E_D ||mu(s) - a||^2 on the demo transitions.
#
# The default is robust to its seed because of `input_noise`. With it, bucket loading's BC reference
# (the 10 shipped sand demos, evaluated alone over 20 sand episodes) succeeded 1.00 for each of
# seeds 0, 10, 11 and 12. Without it, the same seeds succeeded 0.15 / 0.05 / 0.00 / 0.00 (a failure
# traced under the earlier 4-entry observation: a small drift of the bucket angle fed back into the
# bucket reference, the bucket racked back before the pile, an "empty lift"). The noise teaches mu that
# states near a demo state keep that state's action. Early stopping on held-out episodes,
# weight decay, action weights and an ensemble are options; see benchmarks/bench_reference.py.
# Measured on bucket (seeds 0 / 10 / 11 / 12): early stopping alone (val_episodes=2, no noise)
# 0.00 / 0.95 / 0.95 / 0.00; ref=td3bc (5,000 steps, ~10x the cost) 1.00 / 0.85 / 1.00 / 0.00;
# input_noise 0.3 as good as 0.1; input_noise 0.03 gave 0.25 for seed 0. Open drawer (30 shipped
# noisy demos, 10 episodes, seeds 0 / 10) prefers less noise: 0.30 / 0.80 at 0.1, 1.00 / 0.70 at
# 0.03, 1.00 / 0.60 without; with 0.03 and a 5-member ensemble, seeds 10 / 11 / 12 succeeded
# 1.00 / 1.00 / 0.90 (about 25 s of training each): the drawer's task_defaults set both.
kind: bc                   # bc | td3bc
steps: 2000                # gradient steps (per ensemble member)
lr: 3.0e-4                 # Adam learning rate
batch_size: 256            # demo transitions per step (all of them when fewer)
input_noise: null          # Gaussian noise on training observations, in demo std units; null = the env's task_defaults.ref.input_noise (bucket 0.1, drawer 0.03), else 0
weight_decay: 0.0          # decoupled weight decay (AdamW); 0 = Adam
normalize_obs: true        # standardise observations with the demo mean / std (buffers in the checkpoint)
normalize_actions: false   # weight each action dimension's error by 1 / Var_D(a) (MSE on standardised actions)
val_episodes: 0            # hold out this many whole demo episodes; keep the weights of the best validation step
val_interval: 100          # gradient steps between two validation losses
ensemble: null             # members with their own init, batches and held-out episodes; mu = their mean; null = the env's task_defaults.ref.ensemble (drawer 5), else 1
net:                       # deterministic tanh policy (same shape as the RL actor)
  hidden: [256, 256]
  activation: ReLU
