"""The local launcher: each cell a ``drlr train`` subprocess pinned to one core, with one thread."""

from __future__ import annotations

import ctypes
import datetime as dt
import os
import queue
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drlr import DrlrError
from drlr.sweep.grid import Cell, Grid
from drlr.sweep.record import CellLock, cell_state

# ------------------------------------------------------------------------------- the launcher


def usable_cores(option: Any) -> list[int]:
    if option is None:
        return sorted(os.sched_getaffinity(0))
    cores = [int(c) for c in str(option).split(",") if str(c).strip()]
    bad = [c for c in cores if c not in os.sched_getaffinity(0)]
    if bad or not cores:
        raise DrlrError(
            f"sweep.cores={option}: use cores from {sorted(os.sched_getaffinity(0))}, e.g. sweep.cores=0,1"
        )
    return cores


def _child_setup(core: int) -> Any:
    """In the cell's process: pin it to ``core`` and die with the sweep (Linux PR_SET_PDEATHSIG)."""

    def setup() -> None:
        os.sched_setaffinity(0, {core})
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)
        except OSError:  # pragma: no cover - not glibc
            pass

    return setup


def cell_command(sweep_dir: Path, cell: Cell, grid: Grid, state: str) -> list[str]:
    run_dir = sweep_dir / cell.name
    base = [sys.executable, "-m", "drlr.cli", "train"]
    fixed = ["threads=1", "progress=false"]
    code = [a for a in grid.common if a.startswith("allow_code=")]
    if state == "resume":
        return [*base, f"resume={run_dir}", *fixed, *code]
    return [*base, *grid.common, *cell.overrides, f"run_dir='{run_dir}'", *fixed]


@dataclass
class CellResult:
    cell: Cell
    status: str  # complete | failed | skipped (locked)
    seconds: float = 0.0
    message: str = ""


class LocalLauncher:
    """Runs cells as ``drlr train`` subprocesses, at most one per core at a time."""

    def __init__(self, sweep_dir: Path, grid: Grid, cores: list[int], jobs: int) -> None:
        self.sweep_dir, self.grid = sweep_dir, grid
        self.jobs = max(1, min(jobs, len(cores)))
        self.free: queue.Queue[int] = queue.Queue()
        for core in cores[: self.jobs]:
            self.free.put(core)
        (sweep_dir / "logs").mkdir(parents=True, exist_ok=True)

    def run(self, cells: list[Cell], report: Any) -> list[CellResult]:
        with ThreadPoolExecutor(max_workers=self.jobs) as pool:
            futures = [pool.submit(self._run_cell, c) for c in cells]
            results = []
            for future in futures:
                result = future.result()
                report(result)
                results.append(result)
        return results

    def _run_cell(self, cell: Cell) -> CellResult:
        core = self.free.get()
        try:
            return run_cell(self.sweep_dir, self.grid, cell, f"core {core}", _child_setup(core))
        finally:
            self.free.put(core)


def run_cell(
    sweep_dir: Path, grid: Grid, cell: Cell, where: str, preexec_fn: Any = None
) -> CellResult:
    """One cell as a ``drlr train`` subprocess under its lock: skipped when another process holds
    it, nothing done when complete, restarted from scratch when it has no checkpoint, else
    resumed; its output appended to ``<sweep dir>/logs/<cell>.log``."""
    lock = CellLock(sweep_dir, cell.name)
    if not lock.acquire():
        return CellResult(cell, "skipped", message="running in another process")
    start = time.monotonic()
    try:
        run_dir = sweep_dir / cell.name
        state = cell_state(run_dir)
        if state == "complete":
            return CellResult(cell, "complete", message="already complete")
        if state == "fresh" and run_dir.exists():
            shutil.rmtree(run_dir)  # killed before its first checkpoint: nothing to keep
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        log = sweep_dir / "logs" / f"{cell.name}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "a") as out:
            out.write(f"--- {dt.datetime.now():%Y-%m-%d %H:%M:%S} {state} on {where}\n")
            out.flush()
            proc = subprocess.run(
                cell_command(sweep_dir, cell, grid, state),
                stdout=out,
                stderr=subprocess.STDOUT,
                env=env,
                preexec_fn=preexec_fn,
            )
        seconds = time.monotonic() - start
        if proc.returncode == 0 and cell_state(run_dir) == "complete":
            return CellResult(cell, "complete", seconds, f"{state} -> complete on {where}")
        return CellResult(
            cell, "failed", seconds, f"exit {proc.returncode}: {_last_error(log)}; log: {log}"
        )
    finally:
        lock.release()


def _last_error(log: Path) -> str:
    lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln.lower()]
    return (errors or lines or ["no output"])[-1][:300]
