"""A collector worker that dies (killed, out of memory, a crash in the env) stops the run cleanly.

TorchRL's multi-process collectors check their workers while they wait for a batch and raise
``RuntimeError("At least one process failed: worker <i> (exit code <c>) ...")`` within seconds of
a death, after terminating the other workers. The learner's state in the main process is intact
at that point (the error comes between update rounds, or from the weight push that ends one), so
:meth:`drlr.run.training.TrainingRun.train` writes a checkpoint at the frames collected so far and
stops with one line saying which worker died and how to resume; nothing trained is lost.
"""

from __future__ import annotations

import os
import re
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

_FAILED = re.compile(r"At least one process failed: (worker \d+ \(exit code -?\d+\))")


def is_worker_failure(exc: BaseException) -> bool:
    """Whether ``exc`` is a TorchRL collector's report of a dead worker process."""
    return isinstance(exc, RuntimeError) and bool(_FAILED.search(str(exc)))


def worker_failure(exc: BaseException) -> str:
    """``collector worker 1 (exit code -9) died``: the one-line cause."""
    match = _FAILED.search(str(exc))
    return f"collector {match.group(1)} died" if match else "a collector worker died"


class WorkerWatchdog(threading.Thread):
    r"""Checks the collector's worker processes every ``poll`` seconds while a run trains.

    TorchRL notices a dead worker only where it waits with a timeout; a death during the weight
    push that ends a round leaves the main thread blocked on the dead worker's pipe for ever.
    When a worker is dead and the run has made no progress (``progress()``: frames and gradient
    steps) for ``grace`` seconds, the main thread is stuck: :meth:`fail` runs in this thread,
    ``save(cause)`` writes the checkpoint (the learner is idle, waiting on the pipe) and returns
    the run's one line, which is printed before the process exits with status 2. Whichever thread
    handles a dead worker first :meth:`claim`\ s it; the other leaves it alone.
    """

    def __init__(
        self,
        procs: Sequence[Any],
        progress: Callable[[], Any],
        save: Callable[[str], str],
        poll: float = 1.0,
        grace: float = 10.0,
    ) -> None:
        super().__init__(name="drlr-worker-watchdog", daemon=True)
        self.procs, self.progress, self.save = list(procs), progress, save
        self.poll, self.grace = poll, grace
        self.finished = threading.Event()
        self._claimed = threading.Lock()

    def claim(self) -> bool:
        """True for the first caller only: that thread handles the dead worker."""
        return self._claimed.acquire(blocking=False)

    def dead_worker(self) -> str | None:
        for i, p in enumerate(self.procs):
            if not getattr(p, "_closed", False) and p.exitcode is not None:
                return f"collector worker {i} (exit code {p.exitcode}) died"
        return None

    def run(self) -> None:
        stuck_since, last = None, None
        while not self.finished.wait(self.poll):
            cause, now = self.dead_worker(), self.progress()
            if cause is None or now != last:
                stuck_since, last = (time.monotonic() if cause else None), now
                continue
            if time.monotonic() - stuck_since >= self.grace:
                self.fail(cause)
                return

    def fail(self, cause: str) -> None:
        if not self.claim():
            return  # the main thread is handling it
        print(f"drlr train: error: {self.save(cause)}", file=sys.stderr, flush=True)
        for p in self.procs:
            if p.exitcode is None:
                p.kill()
        os._exit(2)

    def stop(self) -> None:
        self.finished.set()


def watch_workers(
    collector: Any, progress: Callable[[], Any], save: Callable[[str], str]
) -> WorkerWatchdog | None:
    """A started watchdog over a multi-process collector's workers (None for other collectors)."""
    procs = getattr(collector, "procs", None)
    if not procs:
        return None
    watchdog = WorkerWatchdog(procs, progress, save)
    watchdog.start()
    return watchdog
