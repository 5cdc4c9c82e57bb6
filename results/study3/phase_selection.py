"""Where in an episode each selection rule acts with mu, at the end of training: mu's share of the
acting steps per 100-step phase of the episode (``acting/ref_selected_by_step/<phase>.csv``,
logged by every run), the mean of each run's last three readings (about its last 3,000 frames),
then the mean and range over seeds. Writes ``phase-selection.md``; run from the repository root:

    python results/study3/phase_selection.py

The runs are the grid's ``drlr`` and ``ibrl_sac`` cells of the two tasks and this study's cells.
"""

from __future__ import annotations

import csv
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
GRID = HERE.parent / "paper-grid" / "runs"
TASKS = ("open_drawer (sparse)", "bucket_loading (sparse)")
LAST = 3  # readings averaged per run


def runs() -> list[Path]:
    grid = [
        p
        for p in GRID.glob("*-s1?")
        if p.name.split("_-")[1].rsplit("-", 1)[0] in ("drlr", "ibrl_sac")
    ]
    return sorted([*grid, *(HERE / "runs").glob("*-s1?")])


def end_share(path: Path) -> float:
    with path.open() as f:
        values = [float(row[1]) for row in csv.reader(f)]
    tail = values[-LAST:]
    return sum(tail) / len(tail)


def shares(run: Path) -> tuple[dict, dict[str, float]]:
    labels = yaml.safe_load((run / "labels.yaml").read_text())
    folder = run / "metrics" / "scalars" / "acting" / "ref_selected_by_step"
    return labels, {p.stem: end_share(p) for p in sorted(folder.glob("*.csv"))}


def table(task: str, found: list[tuple[dict, dict[str, float]]]) -> list[str]:
    mine = [(lab, s) for lab, s in found if lab["task"] == task]
    phases = sorted({p for _, s in mine for p in s})
    lines = [
        f"### {task}",
        "",
        "| rule | seeds | " + " | ".join(f"steps {p}" for p in phases) + " |",
        "|---|---|" + "---|" * len(phases),
    ]
    for method in sorted({lab["method"] for lab, _ in mine}):
        per_seed = [s for lab, s in mine if lab["method"] == method]
        cells = []
        for p in phases:
            vals = [s[p] for s in per_seed if p in s]
            cells.append(f"{sum(vals) / len(vals):.2f} [{min(vals):.2f}, {max(vals):.2f}]")
        lines.append(f"| `{method}` | {len(per_seed)} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def main() -> None:
    found = [shares(r) for r in runs()]
    lines = [
        "# Where each rule acts with mu (end of training)",
        "",
        "mu's share of the acting steps in each 100-step phase of the episode: each run's last "
        f"{LAST} readings (about its last 3,000 frames) averaged, then the mean [min, max] over "
        "seeds. Written by `python results/study3/phase_selection.py`.",
        "",
    ]
    for task in TASKS:
        lines += table(task, found)
    out = HERE / "phase-selection.md"
    out.write_text("\n".join(lines))
    print(f"written {out}")


if __name__ == "__main__":
    main()
