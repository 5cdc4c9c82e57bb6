"""The inputs of an exported policy file: the observation as the task itself gives it.

A task with a flat Box observation gives one input, ``observation`` ``[batch, obs_dim]`` in the
env's own dtype (float64 for most MuJoCo tasks; the file casts it to float32 as drlr's
``DoubleToFloat`` does). A gymnasium task with a Dict observation (``env=gym``) gives one input
per flattened entry, named as in its layout (:mod:`drlr.data.obs_layout`, e.g. ``achieved_goal``,
``desired_goal``, ``observation``, nested ones ``outer/inner``), each ``[batch, *entry shape]``
in the entry's dtype: the file ravels each, casts it to float32 and concatenates them in the
layout's order, as the env does (:class:`FlattenInputs`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from drlr import DrlrError


@dataclass(frozen=True)
class Input:
    """One input of the file: its name, the shape of one state's entry and its dtype."""

    name: str
    shape: tuple[int, ...]
    dtype: torch.dtype

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def describe(self) -> str:
        dims = ", ".join(["batch", *map(str, self.shape)])
        return f"{self.name} [{dims}] {str(self.dtype).removeprefix('torch.')}"


def _entry(space: Any, name: str) -> Any:
    """``space[name]``, else ``space["a"]["b"]`` for ``name = "a/b"`` (nested Dicts)."""
    if name in space.spaces:
        return space.spaces[name]
    for part in name.split("/"):
        space = space.spaces[part]
    return space


def observation_inputs(
    base_env: Any, layout: Sequence[tuple[str, int]] | None, flat_obs: torch.Tensor
) -> list[Input]:
    """The file's inputs for a task (``base_env``: :func:`drlr.envs.make_base_env` of it)."""
    if layout is None:
        return [Input("observation", tuple(flat_obs.shape[-1:]), flat_obs.dtype)]
    dict_space = base_env.env.observation_space  # the Dict under drlr's DictToBox wrapper
    inputs = []
    for name, size in layout:
        box = _entry(dict_space, name)
        entry = Input(name, tuple(box.shape), torch.from_numpy(np.zeros((), box.dtype)).dtype)
        if entry.size != size:
            raise DrlrError(f"observation entry {name!r}: {entry.size} values, the layout {size}")
        inputs.append(entry)
    return inputs


def split_observation(flat: torch.Tensor, inputs: Sequence[Input]) -> list[torch.Tensor]:
    """The per-input tensors of flat observations ``[batch, obs_dim]`` (inverse of the file's
    flattening; exact: the flat values are float32 copies of the entries)."""
    if len(inputs) == 1 and inputs[0].shape == tuple(flat.shape[-1:]):
        return [flat.to(inputs[0].dtype)]
    parts = torch.split(flat, [i.size for i in inputs], dim=-1)
    return [p.reshape(-1, *i.shape).to(i.dtype) for p, i in zip(parts, inputs, strict=True)]


def feed(inputs: Sequence[Input], arrays: Sequence[np.ndarray]) -> Mapping[str, np.ndarray]:
    """The ``{name: array}`` feed of an onnxruntime session."""
    return {i.name: a for i, a in zip(inputs, arrays, strict=True)}


class FlattenInputs(nn.Module):
    """Ravel each entry, cast it to float32 and concatenate them: the flat observation."""

    def __init__(self, policy: nn.Module) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, *entries: torch.Tensor):
        flat = [e.reshape(e.shape[0], -1).to(torch.float32) for e in entries]
        return self.policy(torch.cat(flat, -1))
