"""The fixed demo buffer (:class:`DemoStorage`) and :class:`MixedSampler`, which draws an online batch and a
demo batch of configured sizes in one call, tags every row with ``is_demo`` and updates the priorities of
online rows only."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import (
    LazyTensorStorage,
    TensorDictPrioritizedReplayBuffer,
    TensorDictReplayBuffer,
)

from drlr import DrlrError
from drlr.data.replay import is_prioritized
from drlr.data.transitions import TRANSITION_KEYS
from drlr.data.uniform_rows import mixed_uniform_rows, reads_uniform_rows, uniform_rows
from drlr.modules.device import on_cpu


class DemoStorage(TensorDictReplayBuffer):
    """A fixed buffer holding the demo transitions (uniform sampling, never overwritten)."""

    def __init__(
        self, demos: TensorDictBase, extra: Mapping[Any, torch.Tensor] | None = None
    ) -> None:
        """``extra``: entries stored with the transitions, one row per transition (e.g. the
        reference's actions of :mod:`drlr.data.reference_actions`)."""
        super().__init__(storage=LazyTensorStorage(max(1, demos.shape[0])))
        self.demos = demos.select(*TRANSITION_KEYS, strict=False)
        self.demos.set("is_demo", torch.ones(demos.shape[0], 1, dtype=torch.bool))
        for key, value in (extra or {}).items():
            self.demos.set(key, value)
        self.extend(self.demos)

    @property
    def states(self) -> torch.Tensor:
        """Observations of all demo transitions ``[N, obs_dim]`` (DRLR's comparison states)."""
        return self.demos["observation"]


def as_transitions(batch: TensorDictBase) -> TensorDictBase:
    """Flatten a collector batch and keep the transition keys (marked online)."""
    flat = batch.reshape(-1)
    out = flat.select(*TRANSITION_KEYS, strict=False)
    out.set("is_demo", torch.zeros(flat.shape[0], 1, dtype=torch.bool))
    return out


class MixedSampler:
    """Draws ``batch_size`` online rows and ``demo_batch_size`` demo rows in one call.

    Demo rows get ``index = -1`` (skipped by the priority update) and ``priority_weight = 1``.
    """

    def __init__(
        self,
        online: TensorDictPrioritizedReplayBuffer,
        demos: DemoStorage | None,
        batch_size: int,
        demo_batch_size: int = 0,
        device: torch.device | str | None = None,
    ):
        """``device``: where :meth:`sample` puts each batch (the learner's, when it is not the
        CPU; the storages stay in host memory)."""
        if demo_batch_size and demos is None:
            raise DrlrError(
                "demo_batch_size > 0 needs demonstrations: set demos.path or demo_batch_size=0"
            )
        self.online, self.demos = online, demos
        self.batch_size, self.demo_batch_size = int(batch_size), int(demo_batch_size)
        self.device = None if device is None or on_cpu(device) else device
        self._prioritized = is_prioritized(online)
        self._uniform = reads_uniform_rows(online) and (
            not self.demo_batch_size or reads_uniform_rows(demos)
        )

    def sample(self) -> TensorDictBase:
        """One training batch: ``batch_size`` online rows, then ``demo_batch_size`` demo rows."""
        batch = self._sample()
        return batch if self.device is None else batch.to(self.device, non_blocking=True)

    def _sample(self) -> TensorDictBase:
        if self._uniform:  # the same rows, read from the storages' tensors (drlr.data.uniform_rows)
            if not self.demo_batch_size:
                return uniform_rows(self.online, self.batch_size)
            return mixed_uniform_rows(
                self.online, self.batch_size, self.demos, self.demo_batch_size
            )
        batch = self.online.sample(self.batch_size)
        if not self.demo_batch_size:
            return batch
        demo = self.demos.sample(self.demo_batch_size)
        demo.set("index", torch.full((self.demo_batch_size,), -1, dtype=batch["index"].dtype))
        if "priority_weight" in batch.keys():
            demo.set(
                "priority_weight",
                torch.ones(self.demo_batch_size, dtype=batch["priority_weight"].dtype),
            )
        return torch.cat([batch, demo.select(*batch.keys(True, True))], 0)

    def update_priority(self, batch: TensorDictBase) -> None:
        """Write the loss's ``td_error`` back as priorities of the online rows (prioritized only)."""
        if self._prioritized and "td_error" in batch.keys():
            if self.device is not None:  # the priorities live with the storage, in host memory
                batch = batch.select("index", "td_error", "priority_weight", strict=False).cpu()
            self.online.update_tensordict_priority(batch)
