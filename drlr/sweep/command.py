"""``drlr train -m``: expand the grid, record it, check every cell's config, and launch the incomplete cells."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from drlr import DrlrError
from drlr.sweep.grid import Grid, default_sweep_dir, parse_grid
from drlr.sweep.local import CellResult, LocalLauncher, usable_cores
from drlr.sweep.ray import RayLauncher
from drlr.sweep.record import SWEEP_FILE, cell_state, load_record, recorded_axes, write_record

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
        launcher: Any = RayLauncher(sweep_dir, grid, opts["sweep.address"], jobs)
    else:
        launcher = LocalLauncher(sweep_dir, grid, cores, jobs)
    results = launcher.run(todo, report)
    final = {c.name: cell_state(sweep_dir / c.name) for c in grid.cells}
    print(_summary(sweep_dir, grid, results, final))
    return 0 if all(state == "complete" for state in final.values()) else 1


def _summary(
    sweep_dir: Path,
    grid: Grid,
    results: Sequence[CellResult],
    states: dict[str, str] | None = None,
) -> str:
    """The sweep's last line, from the cells' state on disk now (``states``, read here when not
    given): a cell another process was running may have completed meanwhile, and one still
    running is not this sweep's failure."""
    elsewhere = {r.cell.name for r in results if r.status == "skipped"}
    if states is None:
        states = {c.name: cell_state(sweep_dir / c.name) for c in grid.cells}
    complete = sum(state == "complete" for state in states.values())
    running = sum(states[name] != "complete" for name in elsewhere)
    failed = len(grid.cells) - complete - running
    parts = [f"drlr sweep: {complete} of {len(grid.cells)} cells complete in {sweep_dir}"]
    if running:
        parts.append(f"{running} still running in another process (it reports them)")
    if failed:
        parts.append(f"{failed} not: re-run the same command to retry")
    return "; ".join(parts)
