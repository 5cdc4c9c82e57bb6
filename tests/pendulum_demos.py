"""A small ``.npz`` demo file from 60 random-action Pendulum steps, for tests of demo-using algos."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from drlr.envs import make_env


def write_pendulum_demos(path: Path) -> Path:
    env = make_env({"name": "Pendulum-v1", "max_episode_steps": 20}, seed=3)
    torch.manual_seed(0)
    ep = env.rollout(60, break_when_any_done=False)
    env.close()
    np.savez(
        path,
        observations=ep["observation"].numpy(),
        actions=ep["action"].numpy(),
        rewards=ep["next", "reward"].reshape(-1).numpy(),
        terminations=ep["next", "terminated"].reshape(-1).numpy(),
        truncations=ep["next", "truncated"].reshape(-1).numpy(),
    )
    return path
