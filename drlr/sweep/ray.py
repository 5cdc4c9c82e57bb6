"""``hydra/launcher=ray`` for ``drlr train -m``: the sweep's cells as Ray tasks (docs/ray.md).

Each cell runs as the local launcher runs it (:class:`drlr.sweep.local.LocalLauncher`): a plain ``drlr
train`` subprocess with one torch thread, its output in ``<sweep dir>/logs/<cell>.log``, its lock
in ``.locks/``, resumed from its latest checkpoint when the sweep is run again; but inside a Ray
task of one CPU (``sweep.jobs`` of them at once on the local cluster), on whichever node Ray
picks. ``sweep.address=null`` starts a local Ray cluster of ``sweep.jobs`` CPUs for the sweep;
``sweep.address=auto`` (on a node of a running cluster) or ``ray://<head>:10001`` runs the cells
on that cluster, whose nodes must have drlr installed and see the sweep dir at the same path
(shared storage).

These are plain Ray tasks behind the ``hydra/launcher=ray`` switch, not Hydra's Ray launcher
plugin: drlr's sweeps are not Hydra multiruns (see :mod:`drlr.sweep`), and
hydra-ray-launcher 1.2.2 pins ``cloudpickle<3``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from drlr import DrlrError
from drlr.sweep.local import CellResult
from drlr.sweep.local import run_cell as run_local_cell

INSTALL_HINT = "pip install 'drlr[ray]'"


def run_cell(sweep_dir: Path, grid: Any, cell: Any) -> CellResult:
    """One cell as ``drlr train`` in a subprocess (in a Ray task: Ray reserves its CPU)."""
    return run_local_cell(sweep_dir, grid, cell, f"ray {os.uname()[1]}")


class RayLauncher:
    """Runs cells as Ray tasks of one CPU each; reports each as it finishes."""

    def __init__(self, sweep_dir: Path, grid: Any, address: str | None, jobs: int) -> None:
        try:
            import ray  # noqa: F401
        except ImportError as exc:
            raise DrlrError(f"hydra/launcher=ray needs ray: {INSTALL_HINT}") from exc
        self.sweep_dir, self.grid, self.address, self.jobs = sweep_dir, grid, address, jobs
        (sweep_dir / "logs").mkdir(parents=True, exist_ok=True)

    def run(self, cells: list[Any], report: Callable[[CellResult], None]) -> list[CellResult]:
        import ray

        started = not ray.is_initialized()
        if started:
            local = {"num_cpus": self.jobs} if self.address is None else {}
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False, **local)
        try:
            task = ray.remote(num_cpus=1, max_retries=0)(run_cell)
            pending = {task.remote(self.sweep_dir, self.grid, c): c for c in cells}
            results: dict[str, CellResult] = {}
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                cell = pending.pop(ready[0])
                try:
                    result = ray.get(ready[0])
                except ray.exceptions.RayError as exc:
                    result = CellResult(cell, "failed", message=f"ray: {type(exc).__name__}")
                report(result)
                results[cell.name] = result
            return [results[c.name] for c in cells]
        finally:
            if started:
                ray.shutdown()
