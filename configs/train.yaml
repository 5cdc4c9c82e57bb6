# drlr train: the root config. Every key is documented here or in its group's yaml.
# Override any key on the command line: `drlr train env=bucket_loading algo=drlr seed=11`.
defaults:
  - env: bucket_loading     # task: a project task or a gymnasium Box task (configs/env/)
  - algo: drlr              # method (configs/algo/)
  - collector: single       # single | multisync | multiasync (configs/collector/)
  - logger: default         # csv + W&B (offline without an account or network)
  - ref: bc                 # how a reference policy is trained when the algo needs one (configs/ref/)
  - _self_

seed: 0                     # seeds torch, numpy, python, the collector's envs (+ worker index)
total_frames: 3000          # env frames to collect in the whole run (20 bucket-loading episodes)
init_random_frames: null   # first frames from a uniform random policy (no updates before them); null = the algo's init_random_frames
run_dir: null               # where logs and checkpoints go; null = runs/<env>-<algo>-s<seed>-<time>
resume: null                # a run dir to continue (same run id, same step counter)
log_interval: 1000          # frames between two logs of the same training metric
progress: true              # tqdm bar on a terminal; elsewhere a plain line every 1/20 of the run
threads: 1                  # torch intra-op threads of the learner (1: fastest for small MLPs on a busy CPU)
device: auto                # the learner's device: auto (the GPU when PyTorch sees one, else the CPU) | cpu | cuda | cuda:N

demos:
  path: null                # Minari or LeRobot dataset folder, or .npz; null = the task's shipped demos, if any
  prefill_replay: null      # demo transitions copied into the online replay: all, N (the first N) or 0; null = the algo's
  clip_actions: false       # clip demo actions into the env's action box; false = a demo action outside it is an error
  lerobot_state_keys: null  # a LeRobot dataset's features concatenated into the observation, e.g. [observation.state,observation.environment_state]; null = [observation.state]

reference:
  checkpoint: null          # reference policy file (drlr ref train); null = train one at start
  cache_dir: null           # folder of trained references shared by runs: one of the same ref config, demos and seed is copied, not retrained (drlr.reference.cache)
  eval_episodes: null       # episodes of the reference alone before RL starts, logged as ref/* at step 0; null = eval.episodes, 0 = off

replay:
  capacity: null            # online replay size; null = env.task_defaults.replay_capacity, else 1e6
  alpha: 0.0                # prioritisation exponent (0 = uniform sampling)
  beta: 0.4                 # importance-sampling exponent of prioritized replay
  storage: memory           # memory (RAM, fastest) | memmap (memory-mapped files in the run dir, for buffers larger than RAM)

eval:
  interval: 1500            # frames between evaluations (and at the end)
  episodes: 5               # evaluation episodes (deterministic policy)
  video: false              # write an mp4 of the first episode (and upload it to W&B)

checkpoint:
  interval: 1500            # frames between checkpoints (and at the end)
  keep: 2                   # checkpoints kept on disk
