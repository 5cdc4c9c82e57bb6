# IBRL (the paper's IBRL_TD3): TD3 with a RED-Q critic ensemble; the acting and bootstrap proposals
# pick the reference action mu(s) or the RL action by IBRL's per-sample argmax of the target Q.
name: ibrl
imports: []               # modules imported first, in the trainer and every collector worker, for what they register (a rule: register_rule; docs/architecture.md)
gamma: 0.99                # discount factor (paper Appendix table)
tau: 0.005                 # target soft-update rate per gradient step (IBRL's own code: 0.01)
actor_lr: 3.0e-4           # policy learning rate (paper Appendix table; IBRL's code: 1e-4)
critic_lr: 3.0e-4          # critic learning rate
exploration_std: 0.1       # Gaussian exploration noise std while acting (paper Appendix table)
policy_noise: 0.1          # target-policy smoothing noise std (paper Appendix table)
noise_clip: 0.5            # smoothing noise clip (paper Appendix table)
num_qvalue_nets: 5         # RED-Q ensemble size (paper Appendix table)
num_min: 2                 # target = min over a random pair of the ensemble (RED-Q, IBRL)
loss_function: l2          # critic regression loss
actor_q_reduction: min     # actor maximises the min over the ensemble, as IBRL does (min | mean | first)
init_random_frames: 0      # no uniform-random warm-up: the selector acts from the first step (authors' code)
utd: 5                     # critic updates per env frame (paper Appendix table)
actor_update_interval: 5   # one actor update per env frame (IBRL: 5 critic updates, 1 actor update)
batch_size: 128            # online replay rows per gradient step (paper Appendix table)
demo_batch_size: 0         # demo rows per step (IBRL: demos go into replay, no oversampling)
prefill_replay: all         # every demo transition copied into the online replay (authors' code); or N: the first N
demos_in_loss: true        # demo rows, when sampled, train the losses like replay rows
grad_clip: 1.0             # gradient-norm clip per optimiser (null = off)
# selection (drlr.selection)
uses_reference: true       # the trainer loads or trains a reference policy mu (ref=bc|td3bc)
rule: ibrl                 # a registered selection rule: drlr | drlr_per_sample | drlr_nearest | ibrl | ibrl_soft | none (drlr.selection.registry)
bootstrap_rule: null       # the critic target's rule, if not the acting one (e.g. none: SAC's target while the selector acts); null = rule
pi_episodes: 0.0           # fraction of training episodes pi acts alone (its own data in replay; docs/beyond-the-paper.md); 0 = the selector acts in all
beta: 10.0                 # Boltzmann inverse temperature of ibrl_soft (IBRL, state tasks: 10)
k: 5                       # drlr_nearest: number of nearest demo states per state
metric: euclidean          # drlr_nearest distance: euclidean | mahalanobis (demo Gaussian)
ridge: 1.0e-3              # ridge added to the demo covariance (relative to its mean variance)
compare_batch_size: 128    # demo states drawn per acting step / update for the drlr rules
# beyond the paper (docs/beyond-the-paper.md); off = the published method
bc_weight: 0.0             # Q-filtered behaviour cloning (Nair et al. 2018) weight in the actor loss; 0 = off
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
actor_net:                 # policy network; IBRL uses actor dropout (paper Appendix table: 0.1)
  hidden: [256, 256]
  activation: ReLU
  dropout: 0.1
critic_net:                # Q network of each ensemble member (IBRL state critics: LayerNorm)
  hidden: [256, 256]
  activation: ReLU
  layer_norm: true
