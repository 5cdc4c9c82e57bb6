"""The update round's mean of the stepper's logged scalars, kept in one packed tensor.

TorchRL's ``Trainer`` averages the scalars an ``OptimizationStepper`` returns over the gradient
steps of an update round, key by key (``val * j / (j + 1) + item / (j + 1)``: four tensor
operations and a TensorDict write per key and step). With a dozen scalars and one gradient step
per frame that is about 0.3 ms per step on a CPU, and the stepper's TensorDict of detached scalars
costs as much again. :class:`RoundMean` applies the same formula once per step to all scalars
stacked in one tensor (elementwise the same float operations, so the logged means are bitwise
TorchRL's); :class:`RoundMeanLogHook` hands the means to the trainer's logging at the end of the
round (``post_optim_complete_log``), where TorchRL's own averages would have been logged.

Usage (what :class:`drlr.run.training.TrainingRun` does)::

    round_mean = RoundMean()
    stepper = AlgorithmStepper(algorithm, sampler, grad_clip, demos_in_loss, round_mean=round_mean)
    trainer = Trainer(..., optimization_stepper=stepper)
    RoundMeanLogHook(round_mean).register(trainer)
"""

from __future__ import annotations

import torch
from torchrl.trainers import Trainer

from drlr.run.hook_base import StatelessHook


class RoundMean:
    """Running mean of named scalar tensors over the steps of one update round.

    :meth:`add` takes the step's scalars (a dict of 0-d tensors); :meth:`pop` returns the round's
    means and starts the next round. While every step brings the same keys with one dtype (the
    normal case) they are averaged as one stacked tensor; otherwise key by key, a key first seen
    mid-round averaging from that step on.
    """

    def __init__(self) -> None:
        self._keys: tuple[str, ...] | None = None
        self._packed: torch.Tensor | None = None
        self._by_key: dict[str, tuple[torch.Tensor, int]] | None = None
        self.steps = 0

    def add(self, values: dict[str, torch.Tensor]) -> None:
        """Fold one step's scalars into the round's means (TorchRL's running-mean formula)."""
        j = self.steps
        self.steps += 1
        keys = tuple(values)
        if self._by_key is None and (j == 0 or keys == self._keys) and _one_dtype(values):
            with torch.no_grad():
                vec = torch.stack([v.detach() for v in values.values()])
            if j == 0:
                self._keys, self._packed = keys, vec
            else:
                self._packed = self._packed * j / (j + 1) + vec / (j + 1)
            return
        self._unpack()
        for key, value in values.items():
            mean, n = self._by_key.get(key, (None, 0))
            value = value.detach()
            self._by_key[key] = (value if n == 0 else mean * n / (n + 1) + value / (n + 1), n + 1)

    def _unpack(self) -> None:
        if self._by_key is not None:
            return
        self._by_key = {}
        if self._packed is not None:
            for key, value in zip(self._keys, self._packed.unbind(0), strict=True):
                self._by_key[key] = (value, self.steps - 1)
        self._keys = self._packed = None

    def pop(self) -> dict[str, torch.Tensor]:
        """The round's means (0-d tensors) by key; empty when no step was added. Resets."""
        if self._by_key is not None:
            out = {k: mean for k, (mean, _) in self._by_key.items()}
        elif self._packed is not None:
            out = dict(zip(self._keys, self._packed.unbind(0), strict=True))
        else:
            out = {}
        self._keys = self._packed = self._by_key = None
        self.steps = 0
        return out


def _one_dtype(values: dict[str, torch.Tensor]) -> bool:
    dtypes = {v.dtype for v in values.values()}
    return len(dtypes) == 1 and all(v.ndim == 0 for v in values.values())


class RoundMeanLogHook(StatelessHook):
    """``post_optim_complete_log``: log the round's means of :class:`RoundMean` through the
    trainer (its ``log_interval`` gating per key, as for TorchRL's own averaged losses)."""

    def __init__(self, round_mean: RoundMean) -> None:
        self.round_mean = round_mean

    def __call__(self, optim_steps: int, average_losses=None) -> dict[str, torch.Tensor] | None:
        return self.round_mean.pop() or None

    def register(self, trainer: Trainer, name: str = "round_mean") -> None:
        self._trainer = trainer
        trainer.register_op("post_optim_complete_log", self)
