"""Training progress for a person to read: a tqdm bar on a terminal, plain lines elsewhere.

On a terminal (the bar's stream, stderr, is a TTY) :class:`ProgressBar` redraws one line in
place: frames, frames/s and the last evaluation return. Off a terminal (a file, CI, a scheduler's
log) a bar would write every refresh, hundreds of lines per run, so :class:`ProgressLines`
prints a plain line to stdout every ``total_frames / LINES`` frames instead (at most ``LINES``
lines per run, whatever its length)::

    drlr: 1500/3000 frames (50%), 212 frames/s, eval return -812.3

:func:`make_progress` picks one.
"""

from __future__ import annotations

import math
import sys
import time
from typing import IO, Any

from tensordict import TensorDictBase
from torchrl.trainers import Trainer

from drlr.run.hook_base import StatelessHook
from drlr.run.hooks import EvalCheckpointHook

LINES = 20  # plain progress lines per run, at most


class ProgressBar(StatelessHook):
    """A tqdm bar: frames, frames/s and the last evaluation return."""

    def __init__(self, total: int, initial: int, eval_hook: EvalCheckpointHook) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=initial, unit="frames", dynamic_ncols=True)
        self.eval_hook = eval_hook
        self._last = initial

    def __call__(self, batch: TensorDictBase) -> None:
        frames = self._trainer.collected_frames
        self.bar.update(frames - self._last)
        self._last = frames
        ret = self.eval_hook.last_eval_return
        if ret is not None:
            self.bar.set_postfix_str(f"eval return {ret:.4g}")
        return None

    def close(self) -> None:
        self.bar.close()

    def register(self, trainer: Trainer, name: str = "progress") -> None:
        self._trainer = trainer
        trainer.register_op("post_steps_log", self)
        trainer.register_op("shutdown", self.close)


class ProgressLines(StatelessHook):
    """One plain line every ``ceil(total / LINES)`` frames and at the last frame."""

    def __init__(
        self, total: int, initial: int, eval_hook: EvalCheckpointHook, stream: IO[str] | None = None
    ) -> None:
        self.total, self.eval_hook, self.stream = total, eval_hook, stream
        self.every = max(1, math.ceil(total / LINES))
        self._next = self._mark_after(initial)
        self._t0, self._frames0 = time.perf_counter(), initial

    def _mark_after(self, frames: int) -> int:
        return min((frames // self.every + 1) * self.every, self.total)

    def line(self, frames: int) -> str:
        fps = (frames - self._frames0) / max(time.perf_counter() - self._t0, 1e-9)
        text = f"drlr: {frames}/{self.total} frames ({100 * frames / self.total:.0f}%), {fps:.0f} frames/s"
        ret = self.eval_hook.last_eval_return
        return text if ret is None else f"{text}, eval return {ret:.4g}"

    def __call__(self, batch: TensorDictBase) -> None:
        frames = self._trainer.collected_frames
        if frames >= self._next:
            self._next = self._mark_after(frames) if frames < self.total else math.inf
            print(self.line(frames), file=self.stream or sys.stdout, flush=True)
        return None

    def register(self, trainer: Trainer, name: str = "progress") -> None:
        self._trainer = trainer
        trainer.register_op("post_steps_log", self)


def on_terminal(stream: Any) -> bool:
    """Whether ``stream`` is a terminal (a closed or replaced stream is not)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def make_progress(
    total: int, initial: int, eval_hook: EvalCheckpointHook
) -> ProgressBar | ProgressLines:
    """The bar when stderr (where tqdm draws) is a terminal, else plain lines on stdout."""
    if on_terminal(sys.stderr):
        return ProgressBar(total, initial, eval_hook)
    return ProgressLines(total, initial, eval_hook)
