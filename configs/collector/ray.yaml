# TorchRL's RayCollector: remote collectors on a Ray cluster (see drlr.collectors.ray; pip install 'drlr[ray]').
kind: ray                # single | multisync | multiasync | ray
num_workers: 2           # remote collectors (Ray actors; each runs env.num_envs envs)
frames_per_batch: 200    # frames per update round, split evenly across the workers (weights shipped to them after each)
address: null            # null: start a local Ray cluster for the run; a cluster: auto (on one of its nodes) or ray://<head>:10001
num_cpus: null           # CPUs of the local cluster (address: null); null = all cores
cpus_per_worker: 1       # CPUs each remote collector reserves on the cluster
verify_weights: false    # after each weight update, hash the policy on every worker; stop if one differs from the learner's
connect_timeout: 300      # seconds the learner waits for the workers to join the weight sync (TorchRL's default, 60, is too short on a loaded machine)
