"""Sweeps: ``drlr train -m <overrides>`` trains every cell of a grid, one process per core.

::

    drlr train -m env=open_drawer,bucket_loading algo=drlr,ibrl,sac seed=10,11,12 \\
        total_frames=10000 sweep.dir=sweeps/study1 sweep.jobs=2

- **Grid.** Overrides use Hydra's grammar (:class:`hydra.core.override_parser.overrides_parser.OverridesParser`):
  ``key=a,b,c``, ``seed=range(10,13)``, ``choice(...)``; the cells are the cartesian product of the
  sweep overrides in command order, as Hydra's basic sweeper makes them. Every other override is
  common to all cells.
- **Cells.** Each cell is a plain ``drlr train`` run in ``<sweep dir>/<cell>``, where ``<cell>`` is
  the cell's swept values joined by ``-`` (``open_drawer-drlr-10``); its output goes to
  ``<sweep dir>/logs/<cell>.log``.
- **Local launcher.** ``sweep.jobs`` cells run at once (default: one per usable core), each its own
  process pinned to one core (``sweep.cores``, default: the cores this process may use) with one
  torch/OpenMP thread, and killed with the sweep if the sweep dies.
- **Resume.** The sweep dir records the command and the grid (``sweep.yaml``). Running the same
  command again skips complete cells (latest checkpoint at ``total_frames``), resumes incomplete
  ones from their latest checkpoint, restarts cells killed before their first checkpoint, and
  leaves alone cells another process is running (a lock per cell in ``.locks/``).
- ``sweep.plan_only=true`` writes ``sweep.yaml`` and prints the grid without training; ``drlr
  report`` lists such cells as pending, with their estimated cost.
"""

from __future__ import annotations

import ctypes
import datetime as dt
import fcntl
import itertools
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from drlr import DrlrError, __version__
from drlr.yaml_files import read_yaml

SWEEP_FILE = "sweep.yaml"
# drlr's own sweep options (not passed to the cells), with the Hydra spellings accepted for them.
OPTIONS = {
    "sweep.dir": None,
    "sweep.jobs": None,
    "sweep.cores": None,
    "sweep.plan_only": False,
    "sweep.launcher": "local",  # local | ray (drlr.sweep_ray: cells as Ray tasks)
    "sweep.address": None,  # ray: null = a local cluster of sweep.jobs CPUs; auto | ray://<head>:10001
}
ALIASES = {
    "hydra.sweep.dir": "sweep.dir",
    "hydra.launcher.n_jobs": "sweep.jobs",
    "hydra/launcher": "sweep.launcher",
}
_UNSAFE = re.compile(r"[^A-Za-z0-9_.+-]+")


@dataclass
class Cell:
    """One grid point: its swept overrides, and its run dir name inside the sweep dir."""

    name: str
    overrides: list[str]

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "overrides": list(self.overrides)}


@dataclass
class Grid:
    """The parsed command: common overrides, swept keys and the cells."""

    common: list[str]
    swept: list[str]
    cells: list[Cell]
    options: dict[str, Any] = field(default_factory=dict)


def split_options(args: Sequence[str]) -> tuple[dict[str, Any], list[str]]:
    """(drlr's ``sweep.*`` options, the overrides meant for the cells)."""
    options, rest = dict(OPTIONS), []
    for arg in args:
        key, sep, value = arg.partition("=")
        key = ALIASES.get(key, key)
        if sep and key in OPTIONS:
            options[key] = yaml.safe_load(value) if value else None
        elif key.startswith("sweep."):
            raise DrlrError(f"unknown sweep option {key!r}; known: {', '.join(OPTIONS)}")
        else:
            rest.append(arg)
    return options, rest


def safe_name(text: str) -> str:
    """``text`` as a file name: runs of other characters than letters, digits and ``_.+-``
    become ``_``."""
    return _UNSAFE.sub("_", text).strip("_")


def cell_name(values: Sequence[str]) -> str:
    """The run dir name of a cell: its swept values joined by ``-``, filesystem-safe."""
    return "-".join(safe_name(v) or "_" for v in values)


def parse_grid(args: Sequence[str], axis_keys: Sequence[str] = ()) -> Grid:
    """Expand Hydra sweep overrides into cells (cartesian product, command order).

    A single value of a key in ``axis_keys`` (the swept keys of the sweep already recorded in the
    sweep dir) is an axis of one value, so that ``algo=ibrl`` adds cells to a sweep over
    ``algo=drlr,sac`` instead of counting as a common override."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    options, overrides = split_options(args)
    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException as exc:
        raise DrlrError(f"bad sweep override: {str(exc).strip().splitlines()[0]}") from exc
    common, swept, axes = [], [], []
    for override in parsed:
        key = override.get_key_element()
        if key in ("run_dir", "resume"):
            raise DrlrError(
                f"{key}= is set by the sweep for each cell; use sweep.dir=<dir> instead"
            )
        if override.is_sweep_override():
            swept.append(key)
            axes.append([(key, v) for v in override.sweep_string_iterator()])
        elif key in axis_keys:
            swept.append(key)
            axes.append([(key, override.input_line.split("=", 1)[1])])
        else:
            common.append(override.input_line)
    if not axes:
        raise DrlrError("`drlr train -m` needs at least one sweep override, e.g. seed=10,11,12")
    cells = [
        Cell(cell_name([v for _, v in point]), [f"{k}={v}" for k, v in point])
        for point in itertools.product(*axes)
    ]
    if len({c.name for c in cells}) != len(cells):
        raise DrlrError(
            "two cells of the grid get the same run dir name; make the swept values distinct"
        )
    return Grid(common, swept, cells, options)


def default_sweep_dir(grid: Grid) -> Path:
    """``sweeps/<swept keys>-<short hash of the command>``: the same command gives the same dir."""
    import hashlib

    text = yaml.safe_dump({"common": grid.common, "cells": [c.overrides for c in grid.cells]})
    digest = hashlib.sha1(text.encode()).hexdigest()[:8]
    return Path("sweeps") / f"{cell_name(grid.swept)}-{digest}"


# ----------------------------------------------------------------------------- the sweep record


def recorded_axes(record: dict[str, Any]) -> list[str]:
    """The swept keys of a recorded sweep (from its first cell's overrides)."""
    cells = record.get("cells") or [{}]
    return [o.split("=", 1)[0].lstrip("+~") for o in cells[0].get("overrides", [])]


def write_record(sweep_dir: Path, grid: Grid, command: Sequence[str]) -> None:
    """Write ``sweep.yaml``, or check that the one there records the same common overrides (new
    cells of a grid run in parts are added)."""
    path = sweep_dir / SWEEP_FILE
    record: dict[str, Any]
    if path.exists():
        record = load_record(path)
        if record.get("common") != grid.common:
            raise DrlrError(
                f"{sweep_dir} holds a sweep with other common overrides ({' '.join(record.get('common') or []) or 'none'}); "
                "repeat them exactly, or choose another sweep.dir"
            )
        known = {c["name"] for c in record.get("cells", [])}
        record["cells"] += [c.to_dict() for c in grid.cells if c.name not in known]
    else:
        record = {
            "created": dt.datetime.now().isoformat(timespec="seconds"),
            "drlr_version": __version__,
            "git_commit": _git_commit(),
            "common": grid.common,
            "cells": [c.to_dict() for c in grid.cells],
        }
    record.setdefault("commands", []).append(" ".join(command))
    sweep_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(yaml.safe_dump(record, sort_keys=False))
    os.replace(tmp, path)


def read_record(sweep_dir: str | os.PathLike) -> dict[str, Any]:
    path = Path(sweep_dir) / SWEEP_FILE
    if not path.is_file():
        raise DrlrError(f"{sweep_dir}: no {SWEEP_FILE}; pass a dir written by `drlr train -m`")
    return load_record(path)


RECORD_FIX = (
    "it records the sweep's grid: restore it from a copy, or run the sweep into a new sweep.dir"
)


def load_record(path: Path) -> dict[str, Any]:
    """A ``sweep.yaml``, checked: a mapping whose ``cells`` each have a name and overrides."""
    record = read_yaml(path, dict, "the sweep's grid (common, cells)", RECORD_FIX)
    cells = record.get("cells")
    if not isinstance(cells, list) or not all(
        isinstance(c, dict)
        and isinstance(c.get("name"), str)
        and isinstance(c.get("overrides"), list)
        for c in cells
    ):
        raise DrlrError(f"{path}: 'cells' is not a list of cells (name, overrides): {RECORD_FIX}")
    return record


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


# ------------------------------------------------------------------------------- cell state


def checkpoint_frames(run_dir: Path) -> int | None:
    """Frames of the run's latest complete checkpoint (None: no checkpoint)."""
    latest = run_dir / "checkpoints" / "latest"
    if not latest.is_file():
        return None
    match = re.fullmatch(r"ckpt-(\d+)", latest.read_text().strip())
    if not match or not (run_dir / "checkpoints" / match.group(0) / "state.pt").is_file():
        return None
    return int(match.group(1))


def total_frames(run_dir: Path) -> int | None:
    path = run_dir / "config.yaml"
    if not path.is_file():
        return None
    fix = "restore it from a copy, or delete the run's folder to train it again"
    return int(read_yaml(path, dict, "config keys", fix).get("total_frames") or 0)


def cell_state(run_dir: Path) -> str:
    """``complete`` | ``resume`` (a checkpoint short of total_frames) | ``fresh`` (nothing usable)."""
    frames = checkpoint_frames(run_dir)
    total = None if frames is None else total_frames(run_dir)
    if frames is None or total is None:
        return "fresh"
    return "complete" if frames >= total else "resume"


class CellLock:
    """An exclusive, non-blocking ``flock`` on ``<sweep>/.locks/<cell>.lock`` (released with the
    process, so a killed sweep never leaves a stale lock)."""

    def __init__(self, sweep_dir: Path, name: str) -> None:
        folder = sweep_dir / ".locks"
        folder.mkdir(exist_ok=True)
        self.path = folder / f"{name}.lock"
        self.fd: int | None = None

    def acquire(self) -> bool:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        self.fd = fd
        return True

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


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


# ------------------------------------------------------------------------------------ entry


def check_cells(grid: Grid) -> None:
    """Compose every cell's config before anything trains (a bad key fails in one line)."""
    from drlr.config import compose

    for cell in grid.cells:
        try:
            cfg = compose([*grid.common, *cell.overrides])
        except DrlrError as exc:
            raise DrlrError(f"cell {cell.name}: {exc}") from exc
        if not int(cfg.checkpoint.interval):
            raise DrlrError("a sweep resumes cells from checkpoints: set checkpoint.interval > 0")


def run_sweep(args: Sequence[str], command: Sequence[str] = ()) -> int:
    """``drlr train -m``: expand, record, and train every incomplete cell. Exit 0 when all cells
    are complete, 1 when some failed or run elsewhere."""
    grid = parse_grid(args)
    recorded = Path(grid.options["sweep.dir"] or default_sweep_dir(grid)) / SWEEP_FILE
    if recorded.is_file():
        grid = parse_grid(args, recorded_axes(load_record(recorded)))
    opts = grid.options
    if opts["sweep.launcher"] not in ("local", "ray"):
        raise DrlrError(f"hydra/launcher={opts['sweep.launcher']}: choose local or ray")
    sweep_dir = Path(opts["sweep.dir"] or default_sweep_dir(grid))
    if sweep_dir.exists() and not sweep_dir.is_dir():
        raise DrlrError(f"sweep.dir={sweep_dir} is a file; choose a directory")
    check_cells(grid)
    write_record(sweep_dir, grid, command or ["drlr", "train", "-m", *args])
    states = {c.name: cell_state(sweep_dir / c.name) for c in grid.cells}
    counts = {s: sum(v == s for v in states.values()) for s in ("complete", "resume", "fresh")}
    print(
        f"drlr sweep: {len(grid.cells)} cells in {sweep_dir}: {counts['complete']} complete, "
        f"{counts['resume']} to resume, {counts['fresh']} to start",
        flush=True,
    )
    if opts["sweep.plan_only"]:
        for cell in grid.cells:
            print(f"  {cell.name}: {states[cell.name]}  ({' '.join(cell.overrides)})")
        return 0
    cores = usable_cores(opts["sweep.cores"])
    jobs = int(opts["sweep.jobs"] or len(cores))
    if jobs < 1:
        raise DrlrError(f"sweep.jobs={jobs}: use at least 1")
    todo = [c for c in grid.cells if states[c.name] != "complete"]
    done = {"n": counts["complete"]}

    def report(result: CellResult) -> None:
        done["n"] += result.status == "complete"
        print(
            f"drlr sweep: [{done['n']}/{len(grid.cells)}] {result.cell.name}: {result.status}"
            f" ({result.message}{f', {result.seconds:.0f} s' if result.seconds else ''})",
            flush=True,
        )

    if opts["sweep.launcher"] == "ray":
        from drlr.sweep_ray import RayLauncher

        launcher: Any = RayLauncher(sweep_dir, grid, opts["sweep.address"], jobs)
    else:
        launcher = LocalLauncher(sweep_dir, grid, cores, jobs)
    results = launcher.run(todo, report)
    bad = [r for r in results if r.status != "complete"]
    print(
        f"drlr sweep: {len(grid.cells) - len(bad)} of {len(grid.cells)} cells complete in {sweep_dir}"
        + (f"; {len(bad)} not: re-run the same command to retry" if bad else "")
    )
    return 1 if bad else 0
