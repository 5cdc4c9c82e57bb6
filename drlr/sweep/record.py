"""A sweep dir on disk: its record (``sweep.yaml``), each cell's state, and the lock of a running cell."""

from __future__ import annotations

import datetime as dt
import os
import re
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from drlr import DrlrError, __version__
from drlr.files.file_lock import FileLock
from drlr.files.yaml_files import read_yaml
from drlr.sweep.grid import Grid

SWEEP_FILE = "sweep.yaml"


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
            raise DrlrError(_other_common(sweep_dir, record.get("common") or [], grid.common))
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


def _other_common(sweep_dir: Path, recorded: Sequence[str], given: Sequence[str]) -> str:
    """The one line for a part of a grid whose common overrides differ from the recorded ones."""
    there, here = set(recorded), set(given)
    differ = ", ".join(
        [f"{o} there" for o in recorded if o not in here]
        + [f"{o} here" for o in given if o not in there]
    )
    return (
        f"{sweep_dir} holds a sweep with other common overrides ({differ}); repeat them exactly, "
        "or choose another sweep.dir. A key that changes between the parts of a grid (seed=10 "
        "today, seed=11 tomorrow) must be an axis of the recorded grid: record the whole grid "
        "first (its full command with sweep.plan_only=true), then run it in parts"
    )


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


class CellLock(FileLock):
    """An exclusive, non-blocking ``flock`` on ``<sweep>/.locks/<cell>.lock`` (released with the
    process, so a killed sweep never leaves a stale lock; :class:`drlr.files.file_lock.FileLock`)."""

    def __init__(self, sweep_dir: Path, name: str) -> None:
        folder = sweep_dir / ".locks"
        folder.mkdir(exist_ok=True)
        super().__init__(folder / f"{name}.lock")
