env:
  name: bucket_loading
  max_episode_steps: null
  num_envs: 1
  device: cpu
  success_on_termination: false
  task_metrics:
  - fill_rate
  - end_pose_error
  reward: sparse
  fail_cost: null
  episode_end: terminated
  observe_time: true
  admittance: one_sided
  setting: train
  horizon: 150
  reward_window: 50
  obs_noise: 0.0001
  substeps: 2
  tau_sat: 180000.0
  task_defaults:
    replay_capacity: 200000
    alpha_init: 0.01
    fixed_alpha: true
    ref:
      input_noise: 0.1
algo:
  name: drlr_plus
  imports: []
  gamma: 0.99
  tau: 0.005
  actor_lr: 0.0003
  critic_lr: 0.0003
  alpha_lr: 0.0003
  alpha_init: null
  fixed_alpha: null
  target_entropy: auto
  num_qvalue_nets: 2
  num_min: 2
  loss_function: l2
  actor_q_reduction: min
  init_random_frames: 0
  utd: 1
  actor_update_interval: 1
  batch_size: 128
  demo_batch_size: 128
  prefill_replay: all
  demos_in_loss: false
  grad_clip: 1.0
  uses_reference: true
  rule: drlr
  bootstrap_rule: null
  pi_episodes: 0.5
  beta: 10.0
  k: 5
  metric: euclidean
  ridge: 0.001
  compare_batch_size: 128
  bc_weight: 1.0
  bc_anneal: none
  demos_in_critic: false
  obs_norm: demo
  pretrain_steps: 3000
  pretrain_target: null
  pretrain_noise: null
  critic_warmup_steps: 2000
  bc_filter: none
  q_normalize: 2.5
  bc_target: reference
  actor_rl_weight: 1.0
  actor_net:
    hidden:
    - 256
    - 256
    activation: ReLU
  critic_net:
    hidden:
    - 256
    - 256
    activation: ReLU
collector:
  kind: single
  num_workers: 1
  frames_per_batch: 10
logger:
  backends:
  - csv
  wandb:
    mode: disabled
    project: drlr
    entity: null
    group: null
    tags: []
ref:
  kind: bc
  steps: 2000
  lr: 0.0003
  batch_size: 256
  input_noise: null
  weight_decay: 0.0
  normalize_obs: true
  normalize_actions: false
  val_episodes: 0
  val_interval: 100
  ensemble: null
  net:
    hidden:
    - 256
    - 256
    activation: ReLU
seed: 10
total_frames: 50000
init_random_frames: null
run_dir: runs/s7_drlr_plus-weakbucket_s10
resume: null
log_interval: 1000
progress: true
threads: 1
device: auto
demos:
  path: demos/bucket_n-10_noise-0.4
  prefill_replay: null
  clip_actions: false
  lerobot_state_keys: null
reference:
  checkpoint: null
  cache_dir: refcache
  eval_episodes: null
replay:
  capacity: null
  alpha: 0.0
  beta: 0.4
  storage: memory
eval:
  interval: 3000
  episodes: 5
  video: false
checkpoint:
  interval: 3000
  keep: 1
