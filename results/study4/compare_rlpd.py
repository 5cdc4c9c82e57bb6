"""RLPD's cells against study 4's other methods, from the two summary files (the other cells'
runs were not kept: see README.md). Writes ``rlpd/vs-study4.md``; run from the repository root:

    python results/study4/compare_rlpd.py

P(RLPD > X) is the probability of improvement of drlr's reports (a run of RLPD ends higher than a
run of X; ties count a half), with its stratified-bootstrap 95 % CI, on the final evaluation of
the RL policy alone.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from drlr.report.stats import probability_of_improvement

HERE = Path(__file__).resolve().parent
KEYS = {"eval/rl/return": "return", "eval/rl/success": "success"}


def rows() -> list[dict[str, str]]:
    others = list(csv.DictReader(open(HERE / "summary.csv")))
    rlpd = list(csv.DictReader(open(HERE / "rlpd" / "summary.csv")))
    return [r for r in others if r["method"] != "rlpd"] + rlpd


def final(data: list[dict[str, str]], task: str, method: str, key: str) -> np.ndarray:
    return np.array([float(r[key]) for r in data if r["task"] == task and r["method"] == method])


def table(data: list[dict[str, str]]) -> list[str]:
    lines = [
        "| task | X | RLPD seeds | X seeds | P(RLPD > X), pi's return | P(RLPD > X), pi's success |",
        "|---|---|---|---|---|---|",
    ]
    for task in sorted({r["task"] for r in data}, reverse=True):
        rlpd = {k: final(data, task, "rlpd", k) for k in KEYS}
        for method in sorted({r["method"] for r in data if r["task"] == task} - {"rlpd"}):
            cells = []
            for key in KEYS:
                p, (lo, hi) = probability_of_improvement(rlpd[key], final(data, task, method, key))
                cells.append(f"{p:.2f} [{lo:.2f}, {hi:.2f}]")
            n_x = len(final(data, task, method, "eval/rl/return"))
            lines.append(
                f"| {task} | {method} | {len(rlpd['eval/rl/return'])} | {n_x} | "
                + " | ".join(cells)
                + " |"
            )
    return lines


INTRO = (
    "From `summary.csv` (study 4's cells; their runs were not kept, see README.md) and "
    "`rlpd/summary.csv`, by `python results/study4/compare_rlpd.py`. P(RLPD > X): the chance that "
    "a run of RLPD ends higher than a run of X (ties count a half), with its stratified-bootstrap "
    "95 % CI (drlr's report statistics); with one RLPD seed the CI only resamples X's seeds."
)


def main() -> None:
    out = HERE / "rlpd" / "vs-study4.md"
    title = "# RLPD against study 4's methods (final evaluation, RL policy alone)"
    out.write_text("\n".join([title, "", INTRO, "", *table(rows()), ""]))
    print(f"written {out}")


if __name__ == "__main__":
    main()
