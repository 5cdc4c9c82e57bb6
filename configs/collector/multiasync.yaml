# TorchRL collector: multiasync (see drlr.collectors.make_collector).
kind: multiasync              # single | multisync | multiasync
num_workers: 2        # worker processes (multi-process kinds; each runs env.num_envs envs)
frames_per_batch: 200  # frames per collected batch = one update round (weights shipped to the workers after each)
