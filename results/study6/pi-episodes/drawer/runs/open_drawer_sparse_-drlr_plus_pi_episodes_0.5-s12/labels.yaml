task: open_drawer (sparse)
method: drlr_plus pi_episodes=0.5
seed: 12
complete: true
