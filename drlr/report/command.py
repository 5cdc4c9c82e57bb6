"""``drlr report <sweep or run dirs>... [out=<dir>] [threshold=0.8] [export=false] [pairs=all]
[facet=<key>] [budgets=[<frames>,...]]``.

Aggregates runs over seeds (statistics: :mod:`drlr.report.stats`) and writes into ``out``:

- ``report.md``: the paper's table (mean eval return at the last evaluation, RL policy alone and
  hybrid, per task and method, with mean, IQM and 95 % CIs, the paper's published number beside
  ours), final success, sample efficiency (frames until the RL policy's eval success first reaches
  ``threshold``, censored where never), the probability of improvement between each pair of
  methods (or, with ``pairs=one_change``, each pair that differs in one key), the figures, and the pending cells of the sweeps with their estimated cost;
- ``summary.csv``: one row per run with the numbers the tables aggregate;
- the PNG figures of :mod:`drlr.report.figures`, and with ``facet=<key>`` (``demos.path``) the
  curves and diagnostics once per value of that key of the method labels
  (:mod:`drlr.report.facets`);
- with ``budgets=[30000,60000,100000]``, the return and success tables and P(X > Y) at each of
  those budgets, partial runs counted up to the frames they trained (:mod:`drlr.report.budgets`);
- with ``export=true``, ``runs/<task>-<method>-s<seed>/``: each run's small files (config,
  labels, scalar CSVs; no checkpoints or replay), which ``drlr report <out>/runs`` reads again.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drlr import DrlrError
from drlr.files.paths import safe_name
from drlr.report.budgets import budget_lines, check_budgets
from drlr.report.deployed import LAST, deployed_table, last_mean
from drlr.report.facets import check_facet, facet_figures, facet_lines
from drlr.report.figures import diagnostics, learning_curves, sample_efficiency, short_names
from drlr.report.pairs import check_pairs, describe, method_pairs
from drlr.report.runs import Pending, Run, export_run, load_runs, write_pending
from drlr.report.stats import Estimate, estimate, first_reaching, probability_of_improvement

# The paper's Table eval_reward: mean eval return at the last step, 5 episodes, 350k frames (drawer).
PUBLISHED: dict[tuple[str, str], float] = {
    ("open_drawer (dense)", "ibrl"): 1055,
    ("open_drawer (dense)", "drlr_td3"): 2735,
    ("open_drawer (dense)", "ibrl_sac"): 2747,
    ("open_drawer (dense)", "drlr"): 3455,
    ("open_drawer (sparse)", "ibrl"): 682.6,
    ("open_drawer (sparse)", "drlr_td3"): 2475,
    ("open_drawer (sparse)", "ibrl_sac"): 2150,
    ("open_drawer (sparse)", "drlr"): 3053,
    ("bucket_loading (sparse)", "ibrl"): 71.7,
    ("bucket_loading (sparse)", "drlr_td3"): 76.5,
    ("bucket_loading (sparse)", "ibrl_sac"): 69.9,
    ("bucket_loading (sparse)", "drlr"): 81.8,
}
PAPER_NAMES = {
    "ibrl": "IBRL_TD3",
    "drlr_td3": "Ours_TD3",
    "ibrl_sac": "IBRL_SAC",
    "drlr": "Ours_SAC",
}
DEFAULTS: dict[str, Any] = {
    "out": None,
    "threshold": 0.8,
    "export": False,
    "pairs": "all",
    "facet": None,
    "budgets": None,
}


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or not np.isfinite(x):
        return "-"
    return f"{x:.{digits}g}" if abs(x) < 1000 else f"{x:,.0f}"


def _est(e: Estimate) -> str:
    if not e.n:
        return "-"
    return f"{_fmt(e.mean)} [{_fmt(e.mean_ci[0])}, {_fmt(e.mean_ci[1])}]"


def _iqm(e: Estimate) -> str:
    return "-" if not e.n else f"{_fmt(e.iqm)} [{_fmt(e.iqm_ci[0])}, {_fmt(e.iqm_ci[1])}]"


def _groups(runs: Sequence[Run]) -> dict[str, dict[str, list[Run]]]:
    out: dict[str, dict[str, list[Run]]] = {}
    for run in runs:
        out.setdefault(run.task, {}).setdefault(run.method, []).append(run)
    return out


Value = Callable[[Run, str], "float | None"]


def _finals(group: Sequence[Run], name: str, value: Value = Run.last) -> np.ndarray:
    values = [value(run, name) for run in group]
    return np.array([v for v in values if v is not None], dtype=float)


def _method_name(method: str) -> str:
    paper = PAPER_NAMES.get(method.split()[0])
    return f"{method} ({paper})" if paper and " " not in method else method


def final_table(
    groups: dict[str, dict[str, list[Run]]],
    metric: str,
    published: bool,
    value: Value = Run.last,
) -> list[str]:
    """One row per task and method: ``value`` (the last evaluation, or :func:`last_mean`) of pi
    alone and of the hybrid, over seeds, and the reference alone (``ref/*``, its one evaluation
    before RL starts; ``-`` for methods without one)."""
    lines = [
        "| task | method | seeds | RL alone: mean [95 % CI] | RL alone: IQM [95 % CI] "
        "| hybrid: mean [95 % CI] | hybrid: IQM [95 % CI] | reference alone: mean [95 % CI] |"
        + (" paper |" if published else ""),
        "|---|---|---|---|---|---|---|---|" + ("---|" if published else ""),
    ]
    for task, methods in sorted(groups.items()):
        for method, group in sorted(methods.items()):
            rl = estimate(_finals(group, f"eval/rl/{metric}", value))
            hy = estimate(_finals(group, f"eval/hybrid/{metric}", value))
            ref = estimate(_finals(group, f"ref/{metric}"))
            row = (
                f"| {task} | {_method_name(method)} | {len(group)} | {_est(rl)} | {_iqm(rl)} "
                f"| {_est(hy)} | {_iqm(hy)} | {_est(ref)} |"
            )
            if published:
                row += f" {_fmt(PUBLISHED.get((task, method)))} |"
            lines.append(row)
    return lines


def efficiency_table(groups: dict[str, dict[str, list[Run]]], threshold: float) -> list[str]:
    lines = [
        f"| task | method | seeds reaching RL eval success >= {threshold} | frames per seed (seed: frames; > budget = never) |",
        "|---|---|---|---|",
    ]
    for task, methods in sorted(groups.items()):
        for method, group in sorted(methods.items()):
            cells, reached = [], 0
            for run in sorted(group, key=lambda r: r.seed):
                hit = first_reaching(*run.series("eval/rl/success"), threshold)
                reached += hit is not None
                cells.append(
                    f"{run.seed}: {f'{hit:,.0f}' if hit is not None else f'> {run.frames_done():,}'}"
                )
            lines.append(f"| {task} | {method} | {reached} of {len(group)} | {'; '.join(cells)} |")
    return lines


def gap_table(groups: dict[str, dict[str, list[Run]]]) -> list[str]:
    """Hybrid minus RL policy at the last evaluation, per run: what the deployed policy has not yet
    learned of what the selector does (0 for methods without a reference)."""
    lines = [
        "| task | method | seeds | return gap: mean [95 % CI] | success gap: mean [95 % CI] |",
        "|---|---|---|---|---|",
    ]
    for task, methods in sorted(groups.items()):
        for method, group in sorted(methods.items()):
            gaps = {}
            for metric in ("return", "success"):
                pairs = [
                    (r.last(f"eval/hybrid/{metric}"), r.last(f"eval/rl/{metric}")) for r in group
                ]
                gaps[metric] = np.array(
                    [h - p for h, p in pairs if h is not None and p is not None]
                )
            if not gaps["return"].size:
                continue
            lines.append(
                f"| {task} | {method} | {len(group)} | {_est(estimate(gaps['return']))} "
                f"| {_est(estimate(gaps['success']))} |"
            )
    return lines


def improvement_table(groups: dict[str, dict[str, list[Run]]], pairs: str = "all") -> list[str]:
    """P(X > Y) of the return for the pairs of methods ``pairs`` selects
    (:mod:`drlr.report.pairs`), per task and policy."""
    methods_of_all = sorted({m for methods in groups.values() for m in methods})
    lines = [
        describe(pairs, methods_of_all),
        "",
        "| task | X vs Y | policy | P(X > Y) [95 % CI], final eval return "
        f"| P(X > Y) [95 % CI], mean return of the last {LAST} evaluations |",
        "|---|---|---|---|---|",
    ]
    for task, methods in sorted(groups.items()):
        for x, y in method_pairs(methods, pairs):
            for policy in ("rl", "hybrid"):
                name = f"eval/{policy}/return"
                a, b = _finals(methods[x], name), _finals(methods[y], name)
                if not a.size or not b.size:
                    continue
                steady = _probability(
                    _finals(methods[x], name, last_mean), _finals(methods[y], name, last_mean)
                )
                lines.append(
                    f"| {task} | {x} vs {y} | {policy} | {_probability(a, b)} | {steady} |"
                )
    return lines


def _probability(a: np.ndarray, b: np.ndarray) -> str:
    if not a.size or not b.size:
        return "-"
    p, (lo, hi) = probability_of_improvement(a, b)
    return f"{p:.2f} [{lo:.2f}, {hi:.2f}]"


def update_cost(algo: dict[str, Any]) -> tuple[Any, Any]:
    """What a frame's updates cost: (UTD, critics); methods alike in both train alike fast."""
    return algo.get("utd"), algo.get("num_qvalue_nets")


def estimated_fps(runs: Sequence[Run], pending: Pending) -> float | None:
    """Median of the runs' last ``train/fps``: same task and method, else same method, else the
    same task and update cost (UTD and number of critics), else the same update cost."""
    rules = (
        lambda r: r.task == pending.task and r.method == pending.method,
        lambda r: r.method == pending.method,
        lambda r: (
            r.task == pending.task and update_cost(r.config.get("algo") or {}) == pending.cost
        ),
        lambda r: update_cost(r.config.get("algo") or {}) == pending.cost,
    )
    for same in rules:
        values = [v for r in runs if same(r) and (v := r.last("train/fps"))]
        if values:
            return float(np.median(values))
    return None


def pending_table(pending: Sequence[Pending], runs: Sequence[Run]) -> list[str]:
    if not pending:
        return ["None: every cell of the sweeps read is complete."]
    lines = [
        "| task | method | seed | frames left | estimated cost (core-hours, from the train/fps measured by this report's runs) |",
        "|---|---|---|---|---|",
    ]
    total, unknown = 0.0, 0
    for p in sorted(pending, key=lambda p: (p.task, p.method, p.seed)):
        fps = estimated_fps(runs, p)
        hours = None if fps is None else p.frames_left / fps / 3600
        total += hours or 0.0
        unknown += hours is None
        cost = (
            "unknown (no run of this method measured yet)"
            if hours is None
            else f"{hours:.2f} ({fps:.1f} frames/s)"
        )
        lines.append(f"| {p.task} | {p.method} | {p.seed} | {p.frames_left:,} | {cost} |")
    lines.append(
        f"\nTotal: {total:.1f} core-hours for {len(pending) - unknown} cells"
        + (f", plus {unknown} of unknown cost" if unknown else "")
        + " (training only; evaluation adds to it)."
    )
    return lines


def protocol_lines(runs: Sequence[Run]) -> list[str]:
    lines = []
    for task in sorted({r.task for r in runs}):
        group = [r for r in runs if r.task == task]
        frames = sorted({r.total_frames for r in group})
        evals = sorted(
            {
                (r.config.get("eval", {}).get("interval"), r.config.get("eval", {}).get("episodes"))
                for r in group
            }
        )
        seeds = sorted({r.seed for r in group})
        lines.append(
            f"- {task}: {len(group)} runs, seeds {', '.join(map(str, seeds))}; budget "
            f"{' / '.join(f'{f:,}' for f in frames)} frames; evaluation every "
            + " / ".join(f"{i:,} frames, {e} episodes" for i, e in evals)
        )
    return lines


def write_report(
    paths: Sequence[str],
    out: Path,
    threshold: float = 0.8,
    export: bool = False,
    pairs: str = "all",
    facet: str | None = None,
    budgets: Sequence[int] | None = None,
) -> Path:
    """Read ``paths``, write ``report.md``, ``summary.csv`` and the figures into ``out``;
    ``pairs``: which pairs of methods the probability table compares (:mod:`drlr.report.pairs`);
    ``facet``: a key of the method labels to draw the figures once per value of
    (:mod:`drlr.report.facets`); ``budgets``: frame counts to tabulate every run at
    (:mod:`drlr.report.budgets`)."""
    check_pairs(pairs)
    budgets = check_budgets(budgets)
    runs, pending = load_runs(paths)
    complete = [r for r in runs if r.complete]
    if not complete:
        raise DrlrError(
            f"no complete run under {', '.join(map(str, paths))}: nothing to report yet"
        )
    if facet is not None:
        check_facet(facet, [r.method for r in complete])
    out.mkdir(parents=True, exist_ok=True)
    groups = _groups(complete)
    short = short_names([r.method for r in complete])
    figures = [
        learning_curves(t, rs, out / f"curves-{safe_name(t)}.png", short)
        for t, rs in _by_task(complete)
    ]
    figures.append(
        sample_efficiency(complete, out / "sample_efficiency.png", threshold, short=short)
    )
    figures += [
        diagnostics(t, rs, out / f"diagnostics-{safe_name(t)}.png", short)
        for t, rs in _by_task(complete)
    ]
    if facet is not None:
        figures += [f for t, rs in _by_task(complete) for f in facet_figures(t, rs, facet, out)]
    _write_summary(complete, out / "summary.csv", threshold)
    if export:
        for run in runs:
            export_run(run, out / "runs" / safe_name(f"{run.task}-{run.method}-s{run.seed}"))
        write_pending(pending, out / "runs")
    partial = [r for r in runs if not r.complete]
    text = [
        "# drlr report",
        "",
        f"Read: {', '.join(map(str, paths))}. {len(complete)} complete runs"
        + (f", {len(partial)} partial runs left out of the statistics" if partial else "")
        + ". Statistics over seeds: mean and interquartile mean (IQM) with stratified-bootstrap "
        "95 % confidence intervals (rliable, 2,000 resamples); P(X > Y) is the probability of "
        "improvement. `RL alone` is the deployed policy pi evaluated without the reference; "
        "`hybrid` is the action selector (pi or the reference mu).",
        "",
        "## Protocol",
        "",
        *protocol_lines(complete),
        "",
        "## Final evaluation return (the paper's table format)",
        "",
        "The `paper` column is the published mean eval return at the last step (350k frames on the "
        "drawer, the paper's task rules): compare orderings, not levels, when the budget or the "
        "task rules differ.",
        "",
        *final_table(groups, "return", published=True),
        "",
        *budget_lines(runs, budgets, PUBLISHED, _fmt, pairs, _method_name),
        "## Final evaluation success",
        "",
        *final_table(groups, "success", published=False),
        "",
        f"## Mean of the last {LAST} evaluations",
        "",
        f"Each run's mean over its last {LAST} evaluations ({LAST} x the episodes of one), then "
        "the statistics over seeds: steadier than the final evaluation alone. A run with fewer "
        f"than {LAST} evaluations is left out.",
        "",
        "Return:",
        "",
        *final_table(groups, "return", published=False, value=last_mean),
        "",
        "Success:",
        "",
        *final_table(groups, "success", published=False, value=last_mean),
        "",
        "## Sample efficiency",
        "",
        *efficiency_table(groups, threshold),
        "",
        "## The deployed policy: does pi alone reach the task and keep it?",
        "",
        *deployed_table(groups, threshold),
        "",
        "## Hybrid minus RL policy (what the deployed policy still lacks)",
        "",
        *gap_table(groups),
        "",
        "## Probability of improvement",
        "",
        *improvement_table(groups, pairs),
        "",
        "## Figures",
        "",
        "The legends name each method by a short name:",
        "",
        "| short name | method (overrides) |",
        "|---|---|",
        *[f"| {name} | `{method}` |" for method, name in sorted(short.items(), key=lambda x: x[1])],
        "",
        *facet_lines(complete, facet),
        *[f"![{f.stem}]({f.name})" for f in figures],
        "",
        "## Pending cells",
        "",
        *pending_table(pending, runs),
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(text))
    return path


def _by_task(runs: Sequence[Run]) -> list[tuple[str, list[Run]]]:
    return [(t, [r for r in runs if r.task == t]) for t in sorted({r.task for r in runs})]


def _write_summary(runs: Sequence[Run], path: Path, threshold: float) -> None:
    fields = ["task", "method", "seed", "frames"]
    metrics = [f"eval/{p}/{m}" for p in ("rl", "hybrid") for m in ("return", "success")]
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            [
                *fields,
                *metrics,
                f"rl_frames_to_success_{threshold}",
                *(f"{m}_last{LAST}" for m in metrics),
            ]
        )
        for r in sorted(runs, key=lambda r: (r.task, r.method, r.seed)):
            hit = first_reaching(*r.series("eval/rl/success"), threshold)
            writer.writerow(
                [
                    *(r.task, r.method, r.seed, r.frames_done()),
                    *(r.last(m) for m in metrics),
                    hit,
                    *(_rounded(last_mean(r, m)) for m in metrics),
                ]
            )


def _rounded(x: float | None) -> float | None:
    return None if x is None else round(x, 6)


def report_command(args: Sequence[str]) -> Path:
    """Parse ``drlr report`` arguments (paths, then ``key=value``) and write the report."""
    import yaml

    paths = [a for a in args if "=" not in a]
    opts = dict(DEFAULTS)
    for arg in args:
        key, sep, value = arg.partition("=")
        if not sep:
            continue
        if key not in DEFAULTS:
            raise DrlrError(f"unknown key {key!r}; known keys: {', '.join(DEFAULTS)}")
        opts[key] = yaml.safe_load(value) if value else None
    if not paths:
        raise DrlrError(
            "name at least one sweep dir, run dir or results folder: drlr report <dir>..."
        )
    threshold = opts["threshold"]
    if not isinstance(threshold, (int, float)) or isinstance(threshold, bool):
        raise DrlrError(f"threshold={threshold!r}: use a number, e.g. threshold=0.8")
    out = Path(opts["out"] or Path(paths[0]) / "report")
    return write_report(
        paths,
        out,
        float(threshold),
        bool(opts["export"]),
        opts["pairs"],
        opts["facet"],
        opts["budgets"],
    )
