# Behaviour cloning reference policy mu: min E_D ||mu(s) - a||^2 on the demo transitions.
kind: bc                   # bc | td3bc
steps: 2000                # gradient steps
lr: 3.0e-4                 # Adam learning rate
batch_size: 256            # demo transitions per step (all of them when fewer)
net:                       # deterministic tanh policy (same shape as the RL actor)
  hidden: [256, 256]
  activation: ReLU
