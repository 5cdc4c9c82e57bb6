"""The transition layout (TED): its keys, a dataset's fingerprint, and :func:`transitions`, which builds one."""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

TRANSITION_KEYS: tuple[Any, ...] = (
    "observation",
    "action",
    "is_demo",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
)
# What an episode on disk holds (a transition without the is_demo tag).
EPISODE_KEYS: tuple[Any, ...] = tuple(k for k in TRANSITION_KEYS if k != "is_demo")
_FINGERPRINT_KEYS = tuple(k for k in EPISODE_KEYS if k != ("next", "done"))


def fingerprint(demos: TensorDictBase) -> str:
    """A sha256 of a demo dataset's transitions (what a reference policy was trained on)."""
    h = hashlib.sha256()
    for key in _FINGERPRINT_KEYS:
        h.update(np.ascontiguousarray(demos.get(key).detach().cpu().numpy()).tobytes())
    return h.hexdigest()[:16]


def transitions(
    observations: torch.Tensor,
    actions: torch.Tensor,
    rewards: torch.Tensor,
    next_observations: torch.Tensor,
    terminations: torch.Tensor,
    truncations: torch.Tensor,
    is_demo: bool = True,
) -> TensorDict:
    """Assemble flat arrays ``[N, ...]`` into TED-layout transitions."""
    n = observations.shape[0]
    term = terminations.reshape(n, 1).bool()
    trunc = truncations.reshape(n, 1).bool()
    return TensorDict(
        {
            "observation": observations.float(),
            "action": actions.float(),
            "is_demo": torch.full((n, 1), is_demo),
            "next": {
                "observation": next_observations.float(),
                "reward": rewards.reshape(n, 1).float(),
                "done": term | trunc,
                "terminated": term,
                "truncated": trunc,
            },
        },
        batch_size=[n],
    )
