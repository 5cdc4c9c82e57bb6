task: bucket_loading (sparse)
method: drlr utd=20 actor_update_interval=20 num_qvalue_nets=10 num_min=2 critic_net.layer_norm=true
  actor_q_reduction=mean demos_in_critic=true
seed: 10
complete: true
