# RLPD (Ball et al. 2023): SAC trained on symmetric 50/50 batches of demo and online data, an
# ensemble of LayerNorm critics with the target min over a random pair, actor on the ensemble mean.
name: rlpd
imports: []               # modules imported first, in the trainer and every collector worker, for what they register (a rule: register_rule; docs/architecture.md)
gamma: 0.99                # discount factor
tau: 0.005                 # target soft-update rate per gradient step
actor_lr: 3.0e-4           # policy learning rate
critic_lr: 3.0e-4          # critic learning rate
alpha_lr: 3.0e-4           # entropy-temperature learning rate
alpha_init: 1.0            # initial temperature (RLPD)
fixed_alpha: false         # the temperature is learned (RLPD)
target_entropy: half       # learned-temperature target: half = -|A|/2 (RLPD), auto = -|A|
num_qvalue_nets: 10        # critic ensemble size (RLPD)
num_min: 2                 # target = min over a random pair of the ensemble (RLPD)
loss_function: l2          # critic regression loss
actor_q_reduction: mean    # actor maximises the mean over all critics (RLPD)
init_random_frames: 600    # uniform-random frames before the first update
utd: 20                    # gradient steps per env frame (RLPD: 20; lower it on a CPU)
actor_update_interval: 20  # one actor and temperature update per env frame (RLPD)
batch_size: 128            # online rows per gradient step (RLPD: 256 in all, half online)
demo_batch_size: 128       # demo rows per gradient step (RLPD: the other half)
demos_in_loss: true        # demo rows train the critic and actor (RLPD)
grad_clip: null            # gradient-norm clip per optimiser (RLPD: none)
uses_reference: false      # no reference policy (RLPD learns from the demo rows directly)
rule: none                 # no selection: the RL policy acts and bootstraps
bootstrap_rule: null       # the critic target's rule, if not the acting one (e.g. none: SAC's target while the selector acts); null = rule
# beyond the paper (docs/beyond-the-paper.md); off = the published method
bc_weight: 0.0             # Q-filtered behaviour cloning (Nair et al. 2018) weight in the actor loss; 0 = off (no reference: demo rows only)
bc_anneal: none            # none | selection: scale bc_weight by the step's bootstrap_ref_selected
demos_in_critic: false     # demo rows (demo_batch_size) also train the critic (RLPD); actor stays online
# pi starts at mu (docs/beyond-the-paper.md); 0 / none = off, the published method
obs_norm: none             # pi's input: none (raw states) | demo (standardised with the demo states' mean / std, as mu's)
pretrain_steps: 0          # Adam steps (batch 256, actor_lr) fitting pi's deterministic action to pretrain_target on demo states before RL; 0 = off
pretrain_target: null      # reference (mu's action at the noisy demo state) | demos (the demo action); null = reference when there is one
pretrain_noise: null       # pretraining input noise in demo-std units; null = the reference's input_noise
critic_warmup_steps: 0     # the first N gradient steps train the critic alone; actor and temperature start at step N
bc_filter: q               # rows of the bc_weight term: q (Nair's Q-filter) | none (every row with a target: plain BC, as TD3+BC)
q_normalize: 0.0           # TD3+BC's alpha: the actor's RL term scaled by alpha / mean|Q| (Fujimoto & Gu 2021: 2.5); 0 = off
bc_target: reference       # a* of the bc_weight term off the demo rows: reference (mu's action) | demos (demo rows only, the demonstrator's action)
actor_rl_weight: 1.0       # weight of the actor's RL term (SAC's alpha log pi - Q, TD3's -Q); 0 = BC only: the control arm that tells what RL adds (docs/beyond-the-paper.md)
actor_net:                 # policy network
  hidden: [256, 256]
  activation: ReLU
critic_net:                # Q network of each ensemble member, LayerNorm (RLPD)
  hidden: [256, 256]
  activation: ReLU
  layer_norm: true
