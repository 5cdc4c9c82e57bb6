"""SIGTERM and SIGINT stop a run at the next safe point, with a checkpoint to resume from.

Cluster schedulers send SIGTERM before they kill a job; Ctrl-C sends SIGINT. Either one sets a
flag; at the end of the current update round (after the round's evaluation and checkpoint hooks)
:class:`StopOnSignal` writes a checkpoint at the current frame count, unless one was just written
there, and asks TorchRL's trainer to stop (:meth:`torchrl.trainers.Trainer.request_stop`). The
run then returns normally with ``stopped_by`` set, and ``drlr train`` exits with 128 + the
signal number after one line saying how to resume. A second signal of the same kind acts as it
would without drlr (SIGTERM kills, SIGINT raises KeyboardInterrupt): a stuck run can still be
stopped at once.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from torchrl.trainers import Trainer

from drlr.run.checkpoint import checkpoint_name
from drlr.run.hook_base import StatelessHook

SIGNALS = (signal.SIGTERM, signal.SIGINT)


class StopOnSignal(StatelessHook):
    """A ``post_steps_log`` hook: checkpoint and stop after SIGTERM / SIGINT."""

    def __init__(
        self, checkpoint: Callable[[int], Path], last_checkpoint: Callable[[], Path | None]
    ) -> None:
        self.checkpoint, self.last_checkpoint = checkpoint, last_checkpoint
        self.received: int | None = None
        self.path: Path | None = None
        self._previous: dict[int, Any] = {}

    # ------------------------------------------------------------------ handlers

    def install(self) -> None:
        """Catch the signals (only possible in the main thread; elsewhere a no-op)."""
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in SIGNALS:
            self._previous[sig] = signal.signal(sig, self._on_signal)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _on_signal(self, signum: int, frame: Any) -> None:
        self.received = signum
        signal.signal(
            signum, self._previous.get(signum, signal.SIG_DFL)
        )  # a second one acts at once

    @property
    def name(self) -> str | None:
        return None if self.received is None else signal.Signals(self.received).name

    # --------------------------------------------------------------------- hook

    def __call__(self, batch: Any) -> None:
        if self.received is None or self.path is not None:
            return None
        frames = self._trainer.collected_frames
        last = self.last_checkpoint()
        just_saved = last is not None and last.name == checkpoint_name(frames)
        self.path = last if just_saved else self.checkpoint(frames)
        self._trainer.request_stop(f"{self.name} received")
        return None

    def register(self, trainer: Trainer, name: str = "stop_on_signal") -> None:
        self._trainer = trainer
        trainer.register_op("post_steps_log", self)
