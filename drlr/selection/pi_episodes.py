"""Episodes the RL policy acts alone (``algo.pi_episodes``, beyond the paper: docs/beyond-the-paper.md).

With DRLR's selector acting, the data holds what the hybrid does: wherever mu is chosen, pi's own
action is never taken, so pi's mistakes, and the states they lead to, are never recorded and the
critic never learns their cost. What is deployed is pi alone. ``algo.pi_episodes: p`` makes a
fraction ``p`` of the training episodes pi's alone (its sampled action at every step, as SAC
explores), so that the replay also holds the deployed policy's own trajectories, failures
included. The other episodes act with the selection rule as before.

The choice is made per episode, at its reset, by the :class:`PiEpisodes` transform of the training
env: a draw ``u ~ U(0, 1)`` from torch's generator per env, ``pi_episode = u < p``, carried in the
tensordict through the episode (so the collector's carried tensordict holds it, and an exact resume
continues the same episode the same way). :class:`~drlr.selection.ActionSelector` reads
``pi_episode`` and acts with pi on those rows. Evaluation envs do not have the transform.
``p = 0`` (the default) adds no transform and draws nothing: runs are bitwise what they were.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical
from torchrl.envs import Transform

from drlr import DrlrError

PI_EPISODE_KEY = "pi_episode"


def pi_episodes_fraction(algo_cfg: Mapping[str, Any]) -> float:
    """``algo.pi_episodes`` (absent or null: 0), checked to lie in [0, 1]."""
    value = algo_cfg.get("pi_episodes") or 0.0
    fraction = float(value)
    if not 0.0 <= fraction <= 1.0:
        raise DrlrError(
            f"algo.pi_episodes={value} is the fraction of training episodes pi acts alone: give a number in [0, 1]"
        )
    return fraction


class PiEpisodes(Transform):
    """Marks each training episode, at its reset, as pi's alone with probability ``fraction``.

    Writes ``pi_episode`` (bool, the shape of ``done``) at reset and copies it to every step's
    ``next``. On a partial reset (TorchRL's ``_reset`` mask) only the envs being reset draw anew;
    the others keep their flag. One uniform number is drawn per env at every reset.
    """

    def __init__(self, fraction: float, key: str = PI_EPISODE_KEY) -> None:
        if not 0.0 <= fraction <= 1.0:
            raise DrlrError(f"PiEpisodes fraction={fraction}: give a number in [0, 1]")
        super().__init__(in_keys=[], out_keys=[key])
        self.fraction, self.key = float(fraction), key

    def _done_shape(self) -> torch.Size:
        return self.parent.full_done_spec["done"].shape

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        shape = self._done_shape()
        device = tensordict_reset.device or torch.device("cpu")
        flag = torch.rand(shape, device=device) < self.fraction
        reset = None if tensordict is None else tensordict.get("_reset", None)
        previous = None if tensordict is None else tensordict.get(self.key, None)
        if reset is not None and previous is not None:
            flag = torch.where(reset.reshape(shape), flag, previous.reshape(shape))
        tensordict_reset.set(self.key, flag)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        flag = tensordict.get(self.key, None)
        if flag is None:  # stepped without a reset through this transform: the selector acts
            flag = torch.zeros(self._done_shape(), dtype=torch.bool, device=next_tensordict.device)
        next_tensordict.set(self.key, flag.clone())
        return next_tensordict

    def transform_observation_spec(self, observation_spec):
        observation_spec[self.key] = Categorical(
            2, dtype=torch.bool, shape=self._done_shape(), device=self.parent.device
        )
        return observation_spec

    def __repr__(self) -> str:
        return f"{type(self).__name__}(fraction={self.fraction}, key={self.key!r})"


def training_transforms(algo_cfg: Mapping[str, Any]) -> tuple[Transform, ...]:
    """The transforms the training env gets from the ``algo`` config: :class:`PiEpisodes` when
    ``algo.pi_episodes > 0``, else none."""
    fraction = pi_episodes_fraction(algo_cfg)
    return (PiEpisodes(fraction),) if fraction > 0 else ()
