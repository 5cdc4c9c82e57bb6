# Any gymnasium task with a Box (or Dict of Boxes) observation and a Box action: docs/envs/gym.md.
#   drlr train env=gym env.id=FetchReach-v4 algo=sac
#   drlr train env=gym env.id=my_pkg.envs:MyTask-v0 +env.kwargs.difficulty=2
# Nothing is inherited from the project tasks: the algo's and train.yaml's defaults apply.
# Keys not listed here are an error.
name: ${.id}              # label of run dirs and recorded datasets (default: the id)
id: Pendulum-v1           # gymnasium id, or gymnasium's module:id form (imports module first)
kwargs: null              # keyword arguments of gymnasium.make: env.kwargs={reward_type:dense} or +env.kwargs.reward_type=dense
imports: []               # modules imported before the registry lookup (packages registering envs on import)
max_episode_steps: null   # time limit passed to gymnasium.make; null = the id's registered limit
obs_keys: null            # Dict observations: the entries flattened, in this order; null = all, in the space's order (gymnasium: alphabetical)
success_key: null         # info entry read into `success`; null = is_success or success if the task reports one
num_envs: 1               # envs per collector worker (a SerialEnv when > 1)
success_on_termination: false  # also count a terminated (not truncated) episode as a success when no info key is found
