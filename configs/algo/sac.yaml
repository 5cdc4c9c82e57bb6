# Soft Actor-Critic, no demonstrations in the loss (TorchRL's SACLoss).
name: sac
imports: []               # modules imported first, in the trainer and every collector worker, for what they register (a rule: register_rule; docs/architecture.md)
gamma: 0.99            # discount factor
tau: 0.005             # target-critic soft-update rate, applied after every gradient step
actor_lr: 3.0e-4       # policy learning rate (paper Appendix table)
critic_lr: 3.0e-4      # critic learning rate
alpha_lr: 3.0e-4       # entropy-temperature learning rate
alpha_init: null       # initial temperature; null = the env's task_defaults.alpha_init (else 1.0)
fixed_alpha: null      # keep the temperature fixed; null = the env's task_defaults.fixed_alpha
target_entropy: auto   # target entropy of the learned temperature; auto = -|A|
num_qvalue_nets: 2     # twin critics, target = min over them
loss_function: l2      # critic regression loss (l2 | smooth_l1 | l1)
init_random_frames: 600    # uniform-random frames before the first update
utd: 1                 # gradient steps per collected env frame (update-to-data ratio)
batch_size: 128        # online replay rows per gradient step
demo_batch_size: 0     # demo rows per gradient step (0: demos are not sampled)
demos_in_loss: false   # train the losses on the demo rows too (RLPD), not only on online rows
grad_clip: 1.0         # gradient-norm clip per optimiser (null = off)
actor_net:             # policy network
  hidden: [256, 256]
  activation: ReLU
critic_net:            # Q network
  hidden: [256, 256]
  activation: ReLU
