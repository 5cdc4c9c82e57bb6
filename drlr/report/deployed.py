"""The deployed policy's table of ``drlr report``: does pi alone reach the task and keep it?

What runs on a robot is pi alone (``eval/rl/*``). A run that reaches a success threshold early
and loses it has not learned the task, so this table reads, per run:

- the last three evaluations of pi alone (success), and whether all three are at or above the
  threshold (a seed that *holds* it);
- the first evaluation at which pi alone is at or above the reference alone (``ref/success``,
  evaluated before RL starts);
- the frames and the wall-clock time until pi alone first reaches the threshold. The time is
  read off ``train/fps`` (frames since the start over the wall time since the start, evaluations
  included) at the first log at or after that frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drlr.report.runs import Run
from drlr.report.stats import first_reaching

LAST = 3


def last_evaluations(run: Run, name: str = "eval/rl/success", n: int = LAST) -> list[float]:
    """The values of the last ``n`` evaluations of ``name``, oldest first."""
    steps, values = run.series(name)
    order = np.argsort(steps)
    return [float(v) for v in values[order][-n:]]


def last_mean(run: Run, name: str, n: int = LAST) -> float | None:
    """The mean of the last ``n`` evaluations of ``name``: steadier than the last one alone (5
    episodes each); None when the run has fewer than ``n`` evaluations."""
    last = last_evaluations(run, name, n)
    return float(np.mean(last)) if len(last) == n else None


def holds(run: Run, threshold: float, n: int = LAST) -> bool:
    """Whether pi alone is at or above ``threshold`` in each of its last ``n`` evaluations."""
    last = last_evaluations(run, n=n)
    return len(last) == n and all(v >= threshold for v in last)


def first_at_reference(run: Run, metric: str = "success") -> float | None:
    """The first evaluation frame at which pi alone is at least the reference alone."""
    ref = run.last(f"ref/{metric}")
    if ref is None:
        return None
    return first_reaching(*run.series(f"eval/rl/{metric}"), ref)


def wall_seconds_at(run: Run, frames: float) -> float | None:
    """Wall-clock seconds of the run at ``frames``, from the first ``train/fps`` log at or after it."""
    steps, fps = run.series("train/fps")
    after = np.nonzero(steps >= frames)[0]
    if not after.size:
        return None
    i = after[np.argmin(steps[after])]
    return float(steps[i] / fps[i]) if fps[i] > 0 else None


def _frames(value: float | None, run: Run) -> str:
    return f"{value:,.0f}" if value is not None else f"> {run.frames_done():,}"


def _run_cell(run: Run, threshold: float) -> str:
    hit = first_reaching(*run.series("eval/rl/success"), threshold)
    wall = None if hit is None else wall_seconds_at(run, hit)
    minutes = "" if wall is None else f" ({wall / 60:.0f} min)"
    last = ", ".join(f"{v:.1f}" for v in last_evaluations(run))
    return (
        f"{run.seed}: last [{last}]; >= {threshold} at {_frames(hit, run)}{minutes}; "
        f">= ref at {_frames(first_at_reference(run), run)}"
    )


def deployed_table(groups: dict[str, dict[str, list[Run]]], threshold: float) -> list[str]:
    """One row per task and method (see the module docstring)."""
    lines = [
        f"| task | method | seeds holding RL success >= {threshold} in the last {LAST} evaluations "
        "| mean RL success of the last evaluations | per seed: last evaluations; first frame "
        f">= {threshold} (wall clock); first frame >= the reference alone |",
        "|---|---|---|---|---|",
    ]
    for task, methods in sorted(groups.items()):
        for method, group in sorted(methods.items()):
            runs: Sequence[Run] = sorted(group, key=lambda r: r.seed)
            lasts = np.array(
                [last_evaluations(r) for r in runs if len(last_evaluations(r)) == LAST]
            )
            means = ", ".join(f"{v:.2f}" for v in lasts.mean(0)) if lasts.size else "-"
            held = sum(holds(r, threshold) for r in runs)
            cells = "<br>".join(_run_cell(r, threshold) for r in runs)
            lines.append(f"| {task} | {method} | {held} of {len(runs)} | {means} | {cells} |")
    return lines
