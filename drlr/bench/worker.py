"""drlr's own loop under the bench: a :class:`~drlr.run.training.TrainingRun` timed from outside.

``python -m drlr.bench --worker <spec>`` (internal: ``drlr bench`` starts it) trains for
``spec['stop']`` frames and prints the result line of the frames after ``spec['start']``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

from drlr import DrlrError
from drlr.bench.result import PARTS, report, window_result


class LoopProbe:
    """Per-part CPU time of a :class:`~drlr.run.training.TrainingRun`, measured by wrapping its objects.

    Parts nest (a part started inside another pauses it), so every part is self time and the parts
    never count the same CPU twice. Thread CPU time: a part's cost does not grow when another
    process shares the core.
    """

    def __init__(self) -> None:
        self.total = dict.fromkeys(PARTS, 0.0)
        self._stack: list[list] = []

    def enter(self, name: str) -> None:
        now = time.thread_time()
        if self._stack:
            top = self._stack[-1]
            self.total[top[0]] += now - top[1]
        self._stack.append([name, now])

    def exit(self) -> None:
        now = time.thread_time()
        name, start = self._stack.pop()
        self.total[name] += now - start
        if self._stack:
            self._stack[-1][1] = now

    def wrap(self, obj: Any, attr: str, name: str) -> None:
        """Time ``obj.attr(...)`` calls as ``name`` (an instance attribute shadowing the method)."""
        fn = getattr(obj, attr, None)
        if fn is None:
            return

        def timed(*args, **kwargs):
            self.enter(name)
            try:
                return fn(*args, **kwargs)
            finally:
                self.exit()

        setattr(obj, attr, timed)

    def hook_module(self, module: Any, name: str) -> None:
        """Time an ``nn.Module``'s calls with forward (pre-)hooks."""
        module.register_forward_pre_hook(lambda *_: self.enter(name))
        module.register_forward_hook(lambda *_: self.exit(), always_call=True)

    def attach(self, run: Any) -> None:
        import torch

        collector, algorithm = run.collector, run.algorithm
        self.wrap(collector, "rollout", "collector")
        self.hook_module(collector._wrapped_policy, "acting")
        self.wrap(collector.env, "step_and_maybe_reset", "env")
        self.wrap(run.replay, "extend", "replay")
        self.wrap(run.sampler, "sample", "replay")
        self.wrap(run.sampler, "update_priority", "replay")
        self.hook_module(algorithm.loss, "loss_forward")
        self.wrap(torch.Tensor, "backward", "backward")
        self.wrap(torch.autograd, "backward", "backward")
        self.wrap(torch.nn.utils, "clip_grad_norm_", "optimiser")
        for group in algorithm.optimizers.values():
            self.wrap(group.optimizer, "step", "optimiser")
            self.wrap(group.optimizer, "zero_grad", "optimiser")
        self.wrap(algorithm.target_updater, "step", "target_update")


class WindowMarker:
    """A ``post_steps`` trainer op recording time, CPU and the probe's parts at two frame counts."""

    def __init__(self, run: Any, probe: LoopProbe, start: int, stop: int) -> None:
        self.run, self.probe, self.start, self.stop = run, probe, start, stop
        self.marks: dict[int, tuple[float, float, dict[str, float]]] = {}

    def __call__(self) -> None:
        frames = self.run.trainer.collected_frames
        if frames in (self.start, self.stop):
            self.marks[frames] = (time.perf_counter(), time.process_time(), dict(self.probe.total))

    def result(self) -> dict[str, Any]:
        if set(self.marks) != {self.start, self.stop}:
            raise DrlrError(f"the timed window was not reached (marks at {sorted(self.marks)})")
        (t0, c0, p0), (t1, c1, p1) = self.marks[self.start], self.marks[self.stop]
        parts = {k: p1[k] - p0[k] for k in PARTS}
        return window_result(self.stop - self.start, t1 - t0, c1 - c0, parts)


def run_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Train drlr for ``spec['stop']`` frames, timing the frames after ``spec['start']``."""
    from drlr.config import compose
    from drlr.run.quiet import quiet_libraries
    from drlr.run.training import TrainingRun

    quiet_libraries()
    cfg = compose([*spec["overrides"], f"run_dir={spec['run_root']}-{os.getpid()}"])
    run = TrainingRun(cfg)
    probe = LoopProbe()
    probe.attach(run)
    marker = WindowMarker(run, probe, int(spec["start"]), int(spec["stop"]))
    run.trainer.register_op("post_steps", marker)
    run.train()
    return marker.result()


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) == 2 and argv[0] == "--worker":
        report(run_worker(json.loads(argv[1])))
        return 0
    raise SystemExit("use `drlr bench ...`; `python -m drlr.bench --worker <spec>` is internal")
