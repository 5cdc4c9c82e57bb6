"""The runs a report reads: sweep dirs, run dirs, or folders of exported runs.

A run is a folder with the ``config.yaml`` that ``drlr train`` writes and the scalar CSVs of its
CSV logger (``metrics/scalars/<name>.csv``, rows ``frames,value``). Each run gets three labels:

- ``task``: ``env.name``, plus the reward kind where the env has one (``open_drawer (dense)``);
- ``method``: ``algo.name``, plus the swept keys of its sweep cell other than env, algo and seed
  (``drlr ref=td3bc``), so the variants of a study stay apart; a run outside a sweep gets the keys
  where its config differs from its algo's defaults (:mod:`drlr.report.run_overrides`);
- ``seed``.

:func:`export_run` copies a run's small files (config, labels, the scalar CSVs) into a results
folder; :func:`load_runs` reads such a folder exactly as it reads the original runs.
Cells of a sweep's ``sweep.yaml`` without a complete run are returned as :class:`Pending`.
A report may combine folders written at different times (an export with its ``pending.yaml``, and
the sweep that later ran those cells): a cell counts once, as its complete run where one is read.
"""

from __future__ import annotations

import csv
import os
import shutil
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from drlr import DrlrError
from drlr.files.yaml_files import read_yaml
from drlr.report.run_overrides import run_overrides
from drlr.sweep.record import SWEEP_FILE, cell_state, checkpoint_frames, load_record

LABELS_FILE = "labels.yaml"
EXPORT_FIX = "export the runs again (drlr report ... export=true) or restore the file from a copy"
SKIP_LABEL_KEYS = ("env", "algo", "seed")


@dataclass
class Run:
    path: Path
    task: str
    method: str
    seed: int
    total_frames: int
    config: dict[str, Any]
    scalars: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    complete: bool = True

    def series(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(frames, values) of a scalar, empty arrays when the run never logged it."""
        return self.scalars.get(name, (np.zeros(0), np.zeros(0)))

    def last(self, name: str) -> float | None:
        steps, values = self.series(name)
        return float(values[np.argmax(steps)]) if steps.size else None

    def frames_done(self) -> int:
        return int(max((s.max() for s, _ in self.scalars.values() if s.size), default=0))


@dataclass
class Pending:
    """A grid cell without a complete run: its labels, frames still to train, and where from."""

    task: str
    method: str
    seed: int
    frames_left: int
    source: str
    cost: tuple[Any, Any] = (
        None,
        None,
    )  # (UTD, critics) of its algo: see drlr.report.command.update_cost


def task_label(env: dict[str, Any]) -> str:
    reward = env.get("reward")
    return f"{env.get('name')} ({reward})" if isinstance(reward, str) else str(env.get("name"))


def method_label(algo_name: str, cell_overrides: Sequence[str] = ()) -> str:
    """``algo.name`` plus the cell's other swept keys, ``algo.`` dropped: ``drlr bc_weight=1``.

    The group choices ``env=``, ``algo=``, ``seed=`` and the ``env.*`` keys (the task label's)
    are left out.
    """
    extra = []
    for override in cell_overrides:
        key = override.split("=", 1)[0].lstrip("+~")
        if key in SKIP_LABEL_KEYS or key.startswith("env."):
            continue
        extra.append(override.lstrip("+~").removeprefix("algo."))
    return " ".join([algo_name, *extra])


def read_scalars(run_dir: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    root = run_dir / "metrics" / "scalars"
    out = {}
    for path in sorted(root.rglob("*.csv")) if root.is_dir() else ():
        rows = []
        with open(path, newline="") as f:
            for row in csv.reader(f):
                if len(row) >= 2:
                    try:
                        rows.append((float(row[0]), float(row[1])))
                    except ValueError:
                        continue
        if rows:
            by_step = dict(rows)  # a resumed run may log a step twice: keep the last value
            steps = np.array(sorted(by_step))
            out[str(path.relative_to(root).with_suffix(""))] = (
                steps,
                np.array([by_step[s] for s in steps]),
            )
    return out


def logged_frames(scalars: dict[str, tuple[np.ndarray, np.ndarray]]) -> int | None:
    """The last frame the run logged a scalar at (every series is logged by env frame: the final
    evaluation and the last episodes at ``total_frames``); None where it logged none."""
    ends = [int(steps[-1]) for steps, _ in scalars.values()]
    return max(ends) if ends else None


def read_run(run_dir: Path, cell_overrides: Sequence[str] | None = None) -> Run:
    fix = "restore it from a copy of the run, or leave the run out of the report"
    config = read_yaml(run_dir / "config.yaml", dict, "config keys", fix)
    labels_path = run_dir / LABELS_FILE
    labels = read_yaml(labels_path, dict, "labels", EXPORT_FIX) if labels_path.is_file() else {}
    total = int(config.get("total_frames") or 0)
    scalars = read_scalars(run_dir)
    complete = labels.get("complete")
    if complete is None:
        frames = checkpoint_frames(run_dir)
        if frames is None and not (config.get("checkpoint") or {}).get("interval", 1):
            frames = logged_frames(scalars)  # checkpoint.interval=0 writes none: the metrics tell
        complete = frames is not None and frames >= total
    return Run(
        path=run_dir,
        task=labels.get("task") or task_label(config.get("env") or {}),
        method=labels.get("method")
        or method_label(
            str((config.get("algo") or {}).get("name")),
            run_overrides(config) if cell_overrides is None else cell_overrides,
        ),
        seed=int(labels.get("seed", config.get("seed", 0))),
        total_frames=total,
        config=config,
        scalars=scalars,
        complete=bool(complete),
    )


def label_overrides(common: Sequence[str], cell_overrides: Sequence[str]) -> list[str]:
    """What names a sweep cell's method: the ``algo.*`` keys common to the sweep (a study of one
    variant, e.g. ``algo.utd=5``), then the cell's own swept keys."""
    shared = [o for o in common if o.lstrip("+~").startswith("algo.")]
    return [*shared, *cell_overrides]


def _sweep_runs(sweep_dir: Path) -> tuple[list[Run], list[Pending]]:
    record = load_record(sweep_dir / SWEEP_FILE)
    runs, pending = [], []
    common = record.get("common", [])
    for cell in record.get("cells", []):
        run_dir = sweep_dir / cell["name"]
        if cell_state(run_dir) == "complete":
            runs.append(read_run(run_dir, label_overrides(common, cell["overrides"])))
            continue
        pending.append(_pending_cell(common, cell, run_dir))
        if (run_dir / "config.yaml").is_file():
            partial = read_run(run_dir, label_overrides(common, cell["overrides"]))
            partial.complete = False
            runs.append(partial)
    return runs, pending


def _pending_cell(common: list[str], cell: dict[str, Any], run_dir: Path) -> Pending:
    from drlr.config import compose

    cfg = compose([*common, *cell["overrides"]])
    done = checkpoint_frames(run_dir) or 0
    return Pending(
        task=task_label(dict(cfg.env)),
        method=method_label(str(cfg.algo.name), label_overrides(common, cell["overrides"])),
        seed=int(cfg.seed),
        frames_left=int(cfg.total_frames) - done,
        source=str(run_dir),
        cost=(cfg.algo.get("utd"), cfg.algo.get("num_qvalue_nets")),
    )


def load_runs(paths: Iterable[str | os.PathLike]) -> tuple[list[Run], list[Pending]]:
    """Every run under ``paths`` (sweep dirs, run dirs, folders holding either), and the pending
    cells of the sweeps among them, each cell (task, method, seed) once: a complete run replaces
    the cell's partial runs and its pending entries; of a cell pending in several places, the
    entry with the fewest frames left is kept. Two complete runs of one cell are an error (the
    statistics would count that seed twice)."""
    return reconcile(*_collect(paths))


def _cell(item: Run | Pending) -> tuple[str, str, int]:
    return item.task, item.method, item.seed


def reconcile(runs: Sequence[Run], pending: Sequence[Pending]) -> tuple[list[Run], list[Pending]]:
    """Each cell once (see :func:`load_runs`)."""
    complete: dict[tuple[str, str, int], Run] = {}
    for run in (r for r in runs if r.complete):
        if _cell(run) in complete:
            first = complete[_cell(run)].path
            raise DrlrError(
                f"two complete runs of {run.task} / {run.method} / seed {run.seed}: {first} and "
                f"{run.path}; pass only one of them"
            )
        complete[_cell(run)] = run
    kept = [r for r in runs if r.complete or _cell(r) not in complete]
    left: dict[tuple[str, str, int], Pending] = {}
    for p in pending:
        if _cell(p) not in complete and (
            _cell(p) not in left or p.frames_left < left[_cell(p)].frames_left
        ):
            left[_cell(p)] = p
    return kept, list(left.values())


def _collect(paths: Iterable[str | os.PathLike]) -> tuple[list[Run], list[Pending]]:
    runs: list[Run] = []
    pending: list[Pending] = []
    for raw in paths:
        path = Path(raw)
        if not path.is_dir():
            raise DrlrError(
                f"{path}: not a directory; pass sweep dirs, run dirs or results folders"
            )
        if (path / SWEEP_FILE).is_file():
            r, p = _sweep_runs(path)
            runs, pending = runs + r, pending + p
        elif (path / "config.yaml").is_file():
            runs.append(read_run(path))
        else:
            found = sorted(
                {q.parent for q in path.rglob("config.yaml")}
                | {q.parent for q in path.rglob(SWEEP_FILE)}
            )
            sweeps = [q for q in found if (q / SWEEP_FILE).is_file()]
            inside = [q for q in found if not any(s in q.parents for s in sweeps)]
            if not inside:
                raise DrlrError(f"{path}: holds no run (no config.yaml or {SWEEP_FILE} below it)")
            r, p = _collect(inside)
            runs, pending = runs + r, pending + p
            pending += read_pending(path)
    return runs, pending


PENDING_FILE = "pending.yaml"


def write_pending(pending: Sequence[Pending], folder: Path) -> None:
    """Record pending cells beside exported runs, so a report of the export lists them too."""
    rows = [dict(p.__dict__, cost=list(p.cost)) for p in pending]
    (folder / PENDING_FILE).write_text(yaml.safe_dump(rows, sort_keys=False))


def read_pending(folder: Path) -> list[Pending]:
    path = folder / PENDING_FILE
    rows = read_yaml(path, list, "pending cells", EXPORT_FIX) if path.is_file() else []
    fields = set(Pending.__dataclass_fields__)
    if not all(isinstance(row, dict) and fields - {"cost"} <= set(row) <= fields for row in rows):
        raise DrlrError(
            f"{path}: a row is not a pending cell ({', '.join(sorted(fields))}): {EXPORT_FIX}"
        )
    return [Pending(**dict(row, cost=tuple(row.get("cost") or (None, None)))) for row in rows]


def export_run(run: Run, out: Path) -> Path:
    """Copy a run's small files (config, labels, scalar CSVs; no checkpoints or replay) to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy2(run.path / "config.yaml", out / "config.yaml")
    labels = {"task": run.task, "method": run.method, "seed": run.seed, "complete": run.complete}
    (out / LABELS_FILE).write_text(yaml.safe_dump(labels, sort_keys=False))
    src = run.path / "metrics" / "scalars"
    if src.is_dir():
        shutil.copytree(src, out / "metrics" / "scalars", dirs_exist_ok=True)
    return out
