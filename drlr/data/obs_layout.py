"""Flatten a gymnasium Dict observation into the one ``observation`` vector drlr's networks read.

The **layout** of a Dict observation is the list of its Box entries, each ``(name, size)``, in the
order they are concatenated:

- ``obs_keys`` given (``env.obs_keys``): the entries named there, in that order;
- else every entry, goals included, in the Dict space's own order. gymnasium sorts a Dict's keys
  alphabetically unless the env builds it from an ordered mapping, so the Fetch tasks give
  ``achieved_goal (3), desired_goal (3), observation (10 or 25)``.

A nested Dict is expanded depth-first in its own order, its entries named ``outer/inner``; naming
``outer`` in ``obs_keys`` takes all of it. Each entry is raveled in C order. Demo datasets with
Dict observations are flattened by the same layout (:func:`flatten_arrays`), so an env and its
demos always agree.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from drlr import DrlrError

Layout = list[tuple[str, int]]


def _entries(space: Any, prefix: str) -> Layout:
    if isinstance(space, gym.spaces.Dict):
        return [e for key, sub in space.spaces.items() for e in _entries(sub, f"{prefix}{key}/")]
    name = prefix.rstrip("/")
    if not isinstance(space, gym.spaces.Box):
        raise DrlrError(
            f"observation entry {name!r} is a {type(space).__name__}, not a Box: drlr flattens "
            "Box entries only; leave it out with env.obs_keys=[...]"
        )
    return [(name, int(np.prod(space.shape, dtype=np.int64)))]


def dict_layout(space: Any, obs_keys: Sequence[str] | None = None) -> Layout:
    """The layout of a Dict observation space (see the module docstring)."""
    full = _entries(space, "")
    if obs_keys is None:
        return full
    if isinstance(obs_keys, str) or not len(obs_keys):
        raise DrlrError(f"env.obs_keys must be a non-empty list of entry names, got {obs_keys!r}")
    layout: Layout = []
    for key in obs_keys:
        chosen = [(n, d) for n, d in full if n == key or n.startswith(f"{key}/")]
        if not chosen:
            raise DrlrError(
                f"env.obs_keys: {key!r} is not an entry of the observation; its entries are "
                f"{', '.join(n for n, _ in full)}"
            )
        layout.extend(e for e in chosen if e not in layout)
    return layout


def _lookup(obs: Mapping[str, Any], name: str) -> Any:
    """``obs[name]``, else ``obs["a"]["b"]`` for ``name = "a/b"`` (nested Dicts)."""
    if name in obs:
        return obs[name]
    value: Any = obs
    for part in name.split("/"):
        value = value[part]
    return value


def flatten_arrays(obs: Mapping[str, Any], layout: Layout, batch_dims: int = 0) -> np.ndarray:
    """Concatenate the entries of ``obs`` (nested mappings of arrays) by ``layout``, float32.

    ``batch_dims`` leading dims are kept (1 for the ``[T, ...]`` arrays of a demo episode).
    A missing entry raises ``KeyError`` with its name.
    """
    parts = []
    for name, size in layout:
        try:
            value = np.asarray(_lookup(obs, name), dtype=np.float32)
        except (KeyError, TypeError):
            raise KeyError(name) from None
        lead = value.shape[:batch_dims]
        flat = value.reshape(*lead, -1)
        if flat.shape[-1] != size:
            raise ValueError(f"entry {name!r} has {flat.shape[-1]} values, the env's has {size}")
        parts.append(flat)
    return np.concatenate(parts, axis=-1)


def layout_names(layout: Layout | None) -> list[str]:
    return [name for name, _ in layout or ()]


def describe(layout: Layout | None) -> str:
    """``a(3), b(3), observation(10)``, or ``a flat vector``."""
    if not layout:
        return "a flat vector"
    return ", ".join(f"{n}({d})" for n, d in layout)
