# Gymnasium Pendulum-v1: a dense-reward swing-up, the quick default for checking the pipeline.
name: Pendulum-v1             # gymnasium id or a project task name
max_episode_steps: 200        # time-limit truncation by the step counter (null: the env's own)
num_envs: 1                   # envs per collector worker (batched in one worker process)
success_on_termination: false # count an episode that terminates (not truncates) as a success
task_defaults:                # per-task training settings
  replay_capacity: 100000     # online replay size (the whole default run fits)
