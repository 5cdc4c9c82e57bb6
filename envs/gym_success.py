"""Read a gymnasium task's success flag from its ``info`` dict into drlr's ``success`` entry.

drlr's training metrics, evaluation and end-of-run summary read the boolean ``success`` entry of
the env's output (:mod:`drlr.run.hooks`, :mod:`drlr.run.evaluation`). Gymnasium tasks keep success in
``info`` instead: gymnasium-robotics' ``is_success`` (a NumPy float32 0.0 / 1.0), the ``success``
flag of many manipulation suites (a Python bool or float). :class:`SuccessReader` is a TorchRL
info-dict reader that writes ``success = bool(value)`` for any of them: Python or NumPy bools,
ints and floats, 0-d or one-element arrays (an array is true when any element is non-zero); an
info without the key reads as false. TorchRL's ``default_info_dict_reader`` cannot be used here: it
calls ``.dtype`` on the value and fails on a plain Python float.

With ``env.success_key: null`` the key is detected: the first of :data:`SUCCESS_KEYS` found in the
info of a reset or of one step taken with the middle of the action box.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite
from torchrl.envs.gym_like import BaseInfoDictReader

from drlr import DrlrWarning

SUCCESS_KEYS = ("is_success", "success")


def as_flag(value: Any) -> bool:
    """``bool`` of an info value: None -> False, numbers and arrays -> any element non-zero."""
    if value is None:
        return False
    arr = np.asarray(value)
    if arr.dtype == object:
        arr = np.asarray([bool(v) for v in arr.reshape(-1)])
    return bool(arr.size and np.any(arr != 0))


class SuccessReader(BaseInfoDictReader):
    """Writes ``success`` (bool, shape ``(1,)``) from ``info[key]`` after every reset and step."""

    def __init__(self, key: str) -> None:
        self.key = key
        self._spec = Composite(success=Categorical(2, shape=(1,), dtype=torch.bool), shape=())

    def __call__(self, info_dict: dict[str, Any], tensordict: TensorDictBase) -> TensorDictBase:
        flag = as_flag(info_dict.get(self.key)) if isinstance(info_dict, dict) else False
        tensordict.set("success", torch.tensor([flag], device=tensordict.device))
        return tensordict

    @property
    def info_spec(self) -> Composite:
        return self._spec


def _probe_infos(env: Any) -> list[dict[str, Any]]:
    """The info of a reset and of one step with the middle action (the env is reset after)."""
    import gymnasium as gym

    _, info_reset = env.reset(seed=0)
    space = env.action_space
    action = (
        ((np.asarray(space.low) + np.asarray(space.high)) / 2).astype(space.dtype)
        if isinstance(space, gym.spaces.Box)
        else space.sample()
    )
    info_step = env.step(action)[-1]
    return [info_reset or {}, info_step or {}]


def success_key(env: Any, key: str | None, env_id: str) -> str | None:
    """The info key holding success: ``key`` (checked), else the first of :data:`SUCCESS_KEYS`."""
    infos = _probe_infos(env)
    seen = {k for info in infos for k in info}
    if key is None:
        return next((k for k in SUCCESS_KEYS if k in seen), None)
    if key not in seen:
        warnings.warn(
            DrlrWarning(
                f"env.success_key={key!r}: {env_id} has no info entry {key!r} after a reset or a "
                f"step (entries: {', '.join(sorted(seen)) or 'none'}); success reads as false "
                "until it appears"
            ),
            stacklevel=2,
        )
    return key
