# Bucket loading (the paper's industrial task): a ~20 t wheel loader fills its bucket from a sand or
# stone pile; observation [q1, q2, L_a, tau_e] (the paper's) + t/horizon, 3-dim action [q_d1, q_d2, tau_d].
# Docs: docs/envs/bucket_loading.md.
name: bucket_loading            # project task (drlr.envs.bucket_loading:make_bucket_loading_env)
max_episode_steps: null         # the env ends the episode itself after `horizon` steps
num_envs: 1                     # envs batched in one env (per collector worker); the paper ran 1
device: cpu                     # where the physics steps: cpu, or auto (the learner's device: the task is pure batched torch)
success_on_termination: false   # success is the env's `success` entry, the outcome set at the last step
task_metrics: [fill_rate, end_pose_error]  # per-step entries averaged at episode end
reward: sparse                  # sparse: the paper's R_f + R_e on the last steps, -fail_cost on failure; dense: + potential shaping
fail_cost: null                 # cost of a failed episode at its last step; null: reward_window (50); the paper: 10
episode_end: terminated         # terminated: the cycle's end ends the task (no bootstrap); truncated: a time limit
observe_time: true              # append t/horizon to the paper's four observation entries
admittance: one_sided           # one_sided (what the paper ran on the machine) or two_sided (tracks tau_d)
setting: train                  # train: sand or stone at random; sand / stone: the evaluation settings
horizon: 150                    # control steps per episode at 10 Hz (15 s)
reward_window: 50               # the sparse reward pays R_f + R_e on each of the last 50 steps
obs_noise: 0.0001               # half-width of the uniform white noise on every observation entry
substeps: 2                     # physics substeps per 0.1 s control step (integration dt = 0.05 s)
tau_sat: 180000.0               # admittance saturation torque on the boom load, N m
task_defaults:                  # the paper's per-task training settings (Appendix table)
  replay_capacity: 200000       # online replay buffer size
  alpha_init: 0.01              # initial (here fixed) SAC entropy temperature
  fixed_alpha: true             # do not learn the temperature
  ref:                          # this task's defaults for the configs/ref keys left null
    input_noise: 0.1            # BC input noise (demo std units): BC succeeds 1.00 for seeds 0/10/11/12 (configs/ref/bc.yaml)
