"""Small algorithm configs and random transitions, for the tests that build every algorithm.

``small_algo_cfg(name)``: ``configs/algo/<name>.yaml`` with 16-16 networks, 16 online and at most
8 demo rows; ``random_transitions(n, is_demo)``: ``n`` random transitions of an ``OBS``-dim task
with the 2-d action box ``SPEC``.
"""

from __future__ import annotations

from importlib.resources import files

import torch
import yaml
from torchrl.data import Bounded

from drlr.data import transitions

SPEC = Bounded(-torch.ones(2), torch.ones(2), (2,))
OBS = 3


def random_transitions(n: int, is_demo: bool):
    z = torch.zeros(n, dtype=torch.bool)
    return transitions(
        torch.randn(n, OBS),
        SPEC.rand((n,)),
        torch.randn(n),
        torch.randn(n, OBS),
        z,
        z,
        is_demo=is_demo,
    )


def small_algo_cfg(name: str) -> dict:
    cfg = yaml.safe_load((files("drlr.configs") / "algo" / f"{name}.yaml").read_text())
    for net in ("actor_net", "critic_net"):
        cfg[net] = {**cfg.get(net, {}), "hidden": [16, 16]}
    cfg["batch_size"], cfg["demo_batch_size"] = 16, min(cfg.get("demo_batch_size", 0), 8)
    return cfg
