# Behaviour cloning reference policy mu: min E_D ||mu(s) - a||^2 on the demo transitions.
kind: bc                   # bc | td3bc
steps: 2000                # gradient steps (per ensemble member)
lr: 3.0e-4                 # Adam learning rate
batch_size: 256            # demo transitions per step (all of them when fewer)
weight_decay: 0.0          # decoupled weight decay (AdamW); 0 = Adam
normalize_obs: true        # standardise observations with the demo mean / std (buffers in the checkpoint)
normalize_actions: false   # weight each action dimension's error by 1 / Var_D(a) (MSE on standardised actions)
input_noise: 0.0           # Gaussian noise on training observations, in units of the demo std
val_episodes: 0            # hold out this many whole demo episodes; keep the weights of the best validation step
val_interval: 100          # gradient steps between two validation losses
ensemble: 1                # members trained with their own init, batches and held-out episodes; mu = their mean
net:                       # deterministic tanh policy (same shape as the RL actor)
  hidden: [256, 256]
  activation: ReLU
