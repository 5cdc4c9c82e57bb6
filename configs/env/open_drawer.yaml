# Open drawer (IsaacGymEnvs FrankaCabinet in MuJoCo): a Franka Panda opens a cabinet's top drawer;
# 23-dim observation, 9-dim accumulated joint-target action. Docs: docs/envs/open_drawer.md.
name: open_drawer              # project task (drlr.envs.open_drawer:make_open_drawer_env)
max_episode_steps: null        # the env truncates itself after 500 steps (the original's episode)
num_envs: 1                    # MuJoCo simulations batched in one env (per collector worker)
success_on_termination: false  # success is the env's `success` entry (drawer past 0.39 m this episode)
success_rule: absorbing        # absorbing: success does not end the episode (500 steps, the open
                               #   drawer keeps paying); terminate: success ends it (IsaacGymEnvs)
task_metrics: [drawer_opening] # per-step entries logged as task metrics (metres)
reward: dense                  # dense: the original's reward; sparse: distance gain 2.0 -> 0 (paper)
reset_noise: 0.25              # width of the uniform joint noise at reset (+-0.125 rad per joint)
render_width: 84               # offscreen frame width (pixels) of env.render()
render_height: 84              # offscreen frame height (pixels); use e.g. 480x360 for videos
render_geoms: visual           # robot meshes drawn: visual (detailed) or collision (coarse, faster)
task_defaults:                 # the paper's per-task training settings (Appendix table)
  replay_capacity: 300000      # online replay buffer size
  alpha_init: 0.1              # initial SAC entropy temperature
  fixed_alpha: false           # learn the temperature (target entropy -|A|)
  ref:                          # this task's defaults for the configs/ref keys left null
    input_noise: 0.03          # BC input noise (demo std units): the drawer prefers less than the bucket (configs/ref/bc.yaml)
    ensemble: 5                # BC ensemble members: seeds 10/11/12 succeed 1.00/1.00/0.90 alone (configs/ref/bc.yaml)
