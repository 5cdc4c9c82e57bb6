# TorchRL collector: single (see drlr.collectors.make_collector).
kind: single              # single | multisync | multiasync
num_workers: 1        # worker processes (multi-process kinds; each runs env.num_envs envs)
frames_per_batch: 10   # frames per collected batch = one update round (utd x frames gradient steps); see docs/performance.md
