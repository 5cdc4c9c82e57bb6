"""Running the plan's programs: each a subprocess pinned to one core, one per core at a time,
the order rotated every round."""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from collections.abc import Callable
from typing import Any

from drlr.bench.plan import Job, Plan
from drlr.bench.result import parse_result


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    for key in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env[key] = "1"
    env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("WANDB_SILENT", "true")
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    return env


def _pin(core: int) -> Callable[[], None]:
    return lambda: os.sched_setaffinity(0, {core})


def run_round(jobs: list[Job], cores: list[int], log: Callable[[str], None]) -> list[dict]:
    """Run ``jobs`` with at most one per core, each pinned to its core; results in job order."""
    pending = list(enumerate(jobs))
    running: dict[int, tuple[int, Job, subprocess.Popen, Any, Any]] = {}
    results: list[dict | None] = [None] * len(jobs)
    free = list(cores)
    try:
        _schedule(pending, running, results, free, log)
    finally:
        for _, _, proc, _, _ in running.values():  # a failed program: stop the others
            proc.kill()
    return [r for r in results if r is not None]


def _schedule(pending, running, results, free, log) -> None:
    """Start pending jobs on free cores, collect finished ones, until none is left."""
    while pending or running:
        while pending and free:
            i, job = pending.pop(0)
            core = free.pop(0)
            out, err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
            proc = subprocess.Popen(
                job.command, stdout=out, stderr=err, env=_child_env(), preexec_fn=_pin(core)
            )
            running[core] = (i, job, proc, out, err)
        time.sleep(0.05)
        for core, (i, job, proc, out, err) in list(running.items()):
            if proc.poll() is None:
                continue
            out.seek(0), err.seek(0)
            result = parse_result(job.program, job.env, proc.returncode, out.read(), err.read())
            result.update(env=job.env, program=job.program, core=core)
            results[i] = result
            log(
                f"  {job.env:<16} {job.program:<10} core {core}: {result['steps_per_s']:.1f} steps/s, "
                f"{result['cpu_ms_per_step']:.1f} CPU ms/step"
            )
            del running[core]
            free.append(core)


def run_rounds(plan: Plan, log: Callable[[str], None]) -> list[dict]:
    """Every job once per round; round r starts the job list at offset r and the core list at r."""
    results = []
    n = len(plan.jobs)
    for r in range(plan.rounds):
        order = plan.jobs[r % n :] + plan.jobs[: r % n]
        cores = plan.cores[r % len(plan.cores) :] + plan.cores[: r % len(plan.cores)]
        log(f"drlr bench: round {r + 1}/{plan.rounds}")
        for res in run_round(order, cores, log):
            res["round"] = r
            results.append(res)
    return results
