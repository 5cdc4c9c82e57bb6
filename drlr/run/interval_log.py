"""Training metrics logged as their mean since the key's last log, not the value of the last batch.

TorchRL's ``Trainer._log`` writes a key's *current* value once ``log_interval`` frames have passed
since the key was last written, and keeps every value in between in a history nobody reads. drlr's
hooks compute their metrics per collected batch (10 frames by default) or per update round, so a
logged ``acting/ref_selected`` was the share of mu's actions in the last 10 frames, and
``train/success`` the outcome of the one episode that ended there.

:class:`IntervalMeanTrainer` keeps, per key, the weighted sum and the total weight of the values
since the key's last write, and writes their mean at the frames TorchRL would have written the
current value. A hook gives a value its weight with :class:`Weighted` (the frames of a batch for
acting metrics, the episodes that ended in it for episode metrics); a plain value weighs 1 (one
update round, one diagnostics batch). Levels (:data:`LEVELS`: the replay size, the frames per
second so far) are written as they are. The sums are part of the run's checkpoint
(:meth:`IntervalMeanTrainer.interval_state`), so a resumed run logs what an uninterrupted one does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torchrl.trainers import Trainer

LEVELS = frozenset({"replay/size", "train/fps"})


@dataclass(frozen=True)
class Weighted:
    """A logged value that counts ``weight`` times in its key's interval mean (0: not at all)."""

    value: Any
    weight: float


def _is_scalar(value: Any) -> bool:
    if isinstance(value, torch.Tensor):
        return value.ndim == 0 or value.numel() == 1
    return isinstance(value, int | float) and not isinstance(value, bool)


class IntervalMeanTrainer(Trainer):
    """TorchRL's :class:`~torchrl.trainers.Trainer`, logging each scalar as its interval mean."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # TorchRL's __new__ sets _last_log on the class: every trainer would share one dict, and
        # each new trainer would reset the others'. Each trainer keeps its own.
        self._last_log: dict[str, int] = {}
        self._interval: dict[str, list[float]] = {}  # key -> [weighted sum, total weight]

    def _log(self, log_pbar: bool = False, **kwargs: Any) -> None:
        frames, others = self.collected_frames, {}
        for key, item in kwargs.items():
            value, weight = (item.value, item.weight) if isinstance(item, Weighted) else (item, 1)
            if not _is_scalar(value) or key in LEVELS:
                others[key] = value
                continue
            acc = self._interval.setdefault(key, [0.0, 0.0])
            if weight:
                acc[0] += float(value) * float(weight)
                acc[1] += float(weight)
            # TorchRL's gate, so the logged frames are the ones it would log
            if frames - self._last_log.get(key, 0) > self._log_interval and acc[1] > 0:
                self._last_log[key] = frames
                mean = acc[0] / acc[1]
                acc[0] = acc[1] = 0.0
                if self.logger is not None:
                    self.logger.log_scalar(key, mean, step=frames)
        if others:
            super()._log(log_pbar=log_pbar, **others)
            for key in others:  # TorchRL keeps every value; nothing reads them
                self._log_dict.pop(key, None)

    def interval_state(self) -> dict[str, list[float]]:
        """The sums since each key's last log (for a checkpoint)."""
        return {key: list(acc) for key, acc in self._interval.items()}

    def load_interval_state(self, state: dict[str, list[float]]) -> None:
        self._interval = {str(key): [float(s), float(w)] for key, (s, w) in state.items()}
