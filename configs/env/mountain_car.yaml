# Gymnasium MountainCarContinuous-v0: sparse goal reward (+100 at the flag), hard to explore
# without demonstrations; reaching the flag terminates the episode.
name: MountainCarContinuous-v0  # gymnasium id or a project task name
max_episode_steps: 999          # time-limit truncation by the step counter
num_envs: 1                     # envs per collector worker
success_on_termination: true    # reaching the flag terminates: that is a success
task_defaults: {}               # per-task training settings (replay_capacity, alpha_init, fixed_alpha)
