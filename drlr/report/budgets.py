"""The report's tables at several budgets (``drlr report ... budgets=[30000,60000,100000]``).

A method's ordering can turn with the budget: the paper's claim 1 is made at 350k frames, and a
grid run to 100k also says what held at 30k and 60k. For each budget ``b`` a run is read at its
last evaluation at or before ``b`` frames, and only runs that trained ``b`` frames count at ``b``:
a run stopped at 85k (a session that ended) counts at 30k and 60k, not at 100k, so every budget
compares runs that had the same frames. The tables hold, per budget, the return and success of
pi alone and of the hybrid with their 95 % CIs beside the paper's published number, and
P(X > Y) of the return between methods.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drlr import DrlrError
from drlr.report.pairs import method_pairs
from drlr.report.runs import Run
from drlr.report.stats import estimate, probability_of_improvement

POLICIES = ("rl", "hybrid")


def check_budgets(budgets: object) -> list[int]:
    """``budgets=`` (a list or tuple, or one number) as a sorted list of positive frame counts
    (None or empty = no budget tables)."""
    if budgets is None:
        return []
    values = list(budgets) if isinstance(budgets, (list, tuple)) else [budgets]
    if not all(isinstance(b, int) and not isinstance(b, bool) and b > 0 for b in values):
        raise DrlrError(
            f"budgets={budgets!r}: use a list of positive frame counts, e.g. budgets=[30000,60000]"
        )
    return sorted(set(values))


def value_at(run: Run, name: str, budget: int) -> float | None:
    """``name`` at the run's last evaluation at or before ``budget`` frames; None when the run did
    not train ``budget`` frames or logged ``name`` only later."""
    if run.frames_done() < budget:
        return None
    steps, values = run.series(name)
    before = np.flatnonzero(steps <= budget)
    return float(values[before[np.argmax(steps[before])]]) if before.size else None


def _scores(group: Sequence[Run], name: str, budget: int) -> np.ndarray:
    values = [value_at(run, name, budget) for run in group]
    return np.array([v for v in values if v is not None], dtype=float)


def _cell(scores: np.ndarray, fmt) -> str:
    if not scores.size:
        return "-"
    e = estimate(scores)
    return f"{fmt(e.mean)} [{fmt(e.mean_ci[0])}, {fmt(e.mean_ci[1])}]"


def budget_table(
    groups: dict[str, dict[str, list[Run]]],
    budgets: Sequence[int],
    published: dict[tuple[str, str], float],
    fmt,
    label=str,
) -> list[str]:
    """One row per task, method (named by ``label``) and budget: seeds that reached it, then mean [95 % CI] of the
    return and success of pi alone and of the hybrid at it, and the paper's number."""
    lines = [
        "| task | method | frames | seeds | RL alone return | RL alone success "
        "| hybrid return | hybrid success | paper (its budget) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for task, methods in sorted(groups.items()):
        for method, group in sorted(methods.items()):
            for b in budgets:
                seeds = _scores(group, "eval/rl/return", b).size
                if not seeds:
                    continue
                cells = [
                    _cell(_scores(group, f"eval/{p}/{m}", b), fmt)
                    for p in POLICIES
                    for m in ("return", "success")
                ]
                paper = fmt(published.get((task, method)))
                lines.append(
                    f"| {task} | {label(method)} | {b:,} | {seeds} | {' | '.join(cells)} | {paper} |"
                )
    return lines


def budget_improvement_table(
    groups: dict[str, dict[str, list[Run]]], budgets: Sequence[int], pairs: str = "all"
) -> list[str]:
    """P(X > Y) [95 % CI] of the return at each budget, per task, pair of methods and policy."""
    lines = [
        "| task | X vs Y | policy | " + " | ".join(f"P(X > Y) at {b:,}" for b in budgets) + " |",
        "|---|---|---|" + "---|" * len(budgets),
    ]
    for task, methods in sorted(groups.items()):
        for x, y in method_pairs(methods, pairs):
            for policy in POLICIES:
                name = f"eval/{policy}/return"
                cells = [_probability(methods[x], methods[y], name, b) for b in budgets]
                if any(c != "-" for c in cells):
                    lines.append(f"| {task} | {x} vs {y} | {policy} | {' | '.join(cells)} |")
    return lines


def _probability(xs: Sequence[Run], ys: Sequence[Run], name: str, budget: int) -> str:
    a, b = _scores(xs, name, budget), _scores(ys, name, budget)
    if not a.size or not b.size:
        return "-"
    p, (lo, hi) = probability_of_improvement(a, b)
    return f"{p:.2f} [{lo:.2f}, {hi:.2f}] ({a.size} vs {b.size})"


def budget_lines(
    runs: Sequence[Run],
    budgets: Sequence[int],
    published: dict[tuple[str, str], float],
    fmt,
    pairs: str = "all",
    label=str,
) -> list[str]:
    """The report's section ``At each budget`` (nothing without budgets); ``fmt`` formats a
    number, ``label`` a method's name."""
    if not budgets:
        return []
    groups: dict[str, dict[str, list[Run]]] = {}
    for run in runs:
        groups.setdefault(run.task, {}).setdefault(run.method, []).append(run)
    return [
        "## At each budget",
        "",
        "Each run read at its last evaluation at or before the budget; a run counts at a budget "
        "only if it trained that many frames (runs stopped early count at the smaller budgets). "
        "The `paper` column is the published number at the paper's own budget (350k frames on "
        "the drawer).",
        "",
        *budget_table(groups, budgets, published, fmt, label),
        "",
        "Probability of improvement of the return at each budget (runs of X vs runs of Y):",
        "",
        *budget_improvement_table(groups, budgets, pairs),
        "",
    ]
