"""A user's expert for any task: ``drlr demos record ... expert=module:callable``.

The named object is a **policy function**, called once per step and env:
``action = expert(observation)``, where ``observation`` is the flat float32 NumPy vector the
agent sees (a Dict observation flattened by the env's layout, docs/envs/gym.md) and ``action`` an
array-like of the action's size. It is not a factory: drlr calls it on observations directly. An
expert that keeps state (a random generator, a phase) is a module-level instance of a class with
``__call__``. ``noise`` adds Gaussian noise of that standard deviation (drlr's own generator,
seeded by ``seed``); the action is clipped to the action box.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from drlr import DrlrError


def resolve_expert(target: str) -> Callable[[np.ndarray], Any]:
    """Import ``module:attr`` (``attr`` may be dotted) and check that it is callable."""
    module_name, sep, attr = str(target).partition(":")
    if not sep or not module_name or not attr:
        raise DrlrError(f"expert={target}: write it as module:callable (e.g. my_experts:push)")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise DrlrError(
            f"expert={target}: cannot import {module_name!r} ({type(exc).__name__}: {exc}); "
            "put it on PYTHONPATH"
        ) from exc
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise DrlrError(f"expert={target}: {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise DrlrError(f"expert={target}: {attr!r} is a {type(obj).__name__}, not a callable")
    return obj


class CallableExpert(TensorDictModuleBase):
    """Reads ``observation``, writes ``action = clip(expert(observation) + noise)``, per env."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def __init__(self, target: str, env: EnvBase, noise: float = 0.0, seed: int = 0) -> None:
        super().__init__()
        if noise < 0:
            raise DrlrError(f"expert noise must be >= 0, got {noise}")
        self.target, self.fn = target, resolve_expert(target)
        space = env.action_spec_unbatched.space
        self.register_buffer("low", space.low.float())
        self.register_buffer("high", space.high.float())
        self.noise = float(noise)
        self.rng = np.random.default_rng(seed)

    def _act(self, observation: np.ndarray) -> np.ndarray:
        action = np.asarray(self.fn(observation), dtype=np.float32).reshape(-1)
        if action.shape != tuple(self.low.shape):
            raise DrlrError(
                f"expert={self.target} returned {action.shape[0]} values, the env's action has "
                f"{self.low.shape[0]}"
            )
        return action

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get("observation")
        rows = obs.reshape(-1, obs.shape[-1]).detach().cpu().numpy()
        action = np.stack([self._act(row) for row in rows])
        if self.noise:
            action = action + self.noise * self.rng.standard_normal(action.shape)
        out = torch.as_tensor(action, dtype=torch.float32).reshape(*obs.shape[:-1], -1)
        tensordict.set("action", torch.maximum(torch.minimum(out, self.high), self.low))
        return tensordict
