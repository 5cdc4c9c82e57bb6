# TD3 (TorchRL's TD3Loss), no demonstrations in the loss.
name: td3
imports: []               # modules imported first, in the trainer and every collector worker, for what they register (a rule: register_rule; docs/architecture.md)
gamma: 0.99                # discount factor
tau: 0.005                 # target soft-update rate, applied after every gradient step
actor_lr: 3.0e-4           # policy learning rate
critic_lr: 3.0e-4          # critic learning rate
exploration_std: 0.1       # std of the Gaussian noise added to the actor's action while acting
policy_noise: 0.1          # std of the target-policy smoothing noise
noise_clip: 0.5            # clip of the target-policy smoothing noise
actor_update_interval: 2   # actor (and its target) updated every k critic steps
num_qvalue_nets: 2         # twin critics
loss_function: l2          # critic regression loss
init_random_frames: 600    # uniform-random frames before the first update
utd: 1                     # gradient steps per collected env frame
batch_size: 128            # online replay rows per gradient step
demo_batch_size: 0         # demo rows per gradient step
demos_in_loss: false       # train on the demo rows too
grad_clip: 1.0             # gradient-norm clip per optimiser (null = off)
actor_q_reduction: first     # actor maximises the first critic (TD3)
actor_net:
  hidden: [256, 256]
  activation: ReLU
critic_net:
  hidden: [256, 256]
  activation: ReLU
