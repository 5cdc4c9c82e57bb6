"""Gymnasium Dict observations as one flat ``observation`` Box: :class:`DictToBox` and
:func:`flatten_observation`. The layouts themselves (which entries, in which order, and how a demo
file's arrays are flattened alike) live in :mod:`drlr.data.obs_layout`, beside the demo loaders
that read them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from drlr import DrlrError
from drlr.data.obs_layout import Layout, describe, dict_layout, flatten_arrays, layout_names

__all__ = [
    "DictToBox",
    "Layout",
    "describe",
    "dict_layout",
    "flatten_arrays",
    "flatten_observation",
    "layout_names",
]


class DictToBox(gym.ObservationWrapper):
    """The Dict observation concatenated by ``layout`` into a float32 Box."""

    def __init__(self, env: gym.Env, layout: Layout) -> None:
        super().__init__(env)
        self.layout = layout
        boxes = dict(_boxes(env.observation_space, ""))
        low = np.concatenate([np.asarray(boxes[n].low, np.float32).ravel() for n, _ in layout])
        high = np.concatenate([np.asarray(boxes[n].high, np.float32).ravel() for n, _ in layout])
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)

    def observation(self, observation: Mapping[str, Any]) -> np.ndarray:
        return flatten_arrays(observation, self.layout)


def _boxes(space: Any, prefix: str):
    if isinstance(space, gym.spaces.Dict):
        for key, sub in space.spaces.items():
            yield from _boxes(sub, f"{prefix}{key}/")
    elif isinstance(space, gym.spaces.Box):
        yield prefix.rstrip("/"), space


def flatten_observation(
    env: gym.Env, obs_keys: Sequence[str] | None = None
) -> tuple[gym.Env, Layout | None]:
    """``env`` with a flat float32 Box observation, and its layout (``None``: already a Box)."""
    space = env.observation_space
    if isinstance(space, gym.spaces.Dict):
        layout = dict_layout(space, obs_keys)
        return DictToBox(env, layout), layout
    if obs_keys is not None:
        raise DrlrError(
            f"env.obs_keys={list(obs_keys)} is set, but the observation is a "
            f"{type(space).__name__}, not a Dict: remove env.obs_keys"
        )
    if not isinstance(space, gym.spaces.Box):
        raise DrlrError(
            f"the observation space is a {type(space).__name__}: drlr needs a Box or a Dict of Boxes"
        )
    return env, None
