"""The report's figures (Matplotlib, Agg): PNG files of a fixed size, readable without drlr.

- ``curves-<task>.png``: eval return and success over frames, RL policy alone and hybrid,
  methods overlaid, mean over seeds with a 95 % bootstrap band, and on the hybrid panels one
  marker per reference the runs start from (:func:`references`: the mean of those runs'
  evaluations of the reference alone, before RL starts);

Methods are named in the legends by :func:`short_names` (``report.md`` maps each to its full
override string); the one legend of a figure sits right of the panels.
- ``sample_efficiency.png``: frames until the RL policy's eval success first reaches the
  threshold, one dot per seed (hollow at the budget where never reached: censored);
- ``diagnostics-<task>.png``: the paper's diagnostics: reference-selection fraction (acting and
  bootstrap), Q'(s', mu(s')) against Q'(s', pi(s')) at the bootstrap, the Q-return bias on
  evaluation episodes, and the Mahalanobis distance of replay states to the demo Gaussian.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drlr.report.pairs import label_keys
from drlr.report.runs import Run
from drlr.report.stats import bootstrap_band, first_reaching

FIGSIZE, DPI = (12.0, 8.0), 100  # 1200 x 800 pixels
LEGEND_LEFT = 0.8  # the panels fill the figure up to here; the one legend sits right of them
CURVES = [
    ("eval/rl/return", "RL policy alone: eval return"),
    ("eval/hybrid/return", "hybrid (selector): eval return"),
    ("eval/rl/success", "RL policy alone: eval success"),
    ("eval/hybrid/success", "hybrid (selector): eval success"),
]
DIAGNOSTICS = [
    (
        ("acting/ref_selected", "bootstrap_ref_selected"),
        "reference selected (solid: acting, dashed: bootstrap)",
    ),
    (("bootstrap_q_ref", "bootstrap_q_rl"), "Q'(s', mu(s')) solid vs Q'(s', pi(s')) dashed"),
    (("eval/rl/q_return_bias",), "Q-return bias of the RL policy (eval)"),
    (("demo_mahalanobis",), "Mahalanobis distance of replay states to demos"),
]


REFERENCE_MARKERS = ["x", "+", "^", "v", "s", "D", "*", "P"]


def references(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """The runs grouped by the reference policy they start from, each group named for its
    legend. Runs share a reference where their ``ref`` section, ``demos.path`` and
    ``reference.checkpoint`` are equal (the reference is trained, or loaded, from these alone,
    whatever the algo). The demos are those the method label names where it sets
    ``demos.path`` (a run relabelled as trained on a copy of its data shares that copy's
    marker), else the config's. The name is ``<ref kind> on <demos>`` (``bc on
    demos/expert``), numbered where two references would otherwise share it."""
    groups: dict[str, list[Run]] = {}
    names: dict[str, str] = {}
    for run in runs:
        ref = run.config.get("ref") or {}
        demos = (
            label_keys(run.method).get("demos.path")
            or (run.config.get("demos") or {}).get("path")
            or "the task's demos"
        )
        checkpoint = (run.config.get("reference") or {}).get("checkpoint")
        key = json.dumps([ref, demos, checkpoint], sort_keys=True, default=str)
        name = f"{ref.get('kind', 'reference')} on {demos}"
        names.setdefault(key, f"{name} from {checkpoint}" if checkpoint else name)
        groups.setdefault(key, []).append(run)
    counts: dict[str, int] = {}
    out = {}
    for key in sorted(groups, key=lambda k: names[k]):
        name = names[key]
        if list(names.values()).count(name) > 1:
            counts[name] = counts.get(name, 0) + 1
            name = f"{name} #{counts[name]}"
        out[name] = groups[key]
    return out


def _reference_markers(ax, runs: Sequence[Run], metric: str) -> None:
    """At frame 0 of a hybrid panel, the reference alone (``ref/<metric>``): one black marker
    per reference, the mean over the runs that start from it."""
    groups = references(runs)
    for shape, (name, group) in zip(REFERENCE_MARKERS * len(groups), groups.items(), strict=False):
        values = [v for r in group if (v := r.last(f"ref/{metric}")) is not None]
        if not values:
            continue
        what = "reference alone" if len(groups) == 1 else f"reference:\n{name}"
        ax.plot(
            0,
            np.mean(values),
            shape,
            color="black",
            markersize=10,
            mfc="none",
            label=f"{what} (mean of {len(values)} runs)"
            if len(groups) == 1
            else f"{what} (n={len(values)})",
        )


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def aligned(runs: Sequence[Run], name: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(grid, values [runs, grid]): each run's series interpolated onto the union of its steps up
    to the shortest run's last step; None when fewer than two points are shared."""
    series = [r.series(name) for r in runs]
    series = [(s, v) for s, v in series if s.size]
    if not series:
        return None
    end = min(s.max() for s, _ in series)
    grid = np.unique(np.concatenate([s[s <= end] for s, _ in series]))
    if grid.size < 2:
        return None
    return grid, np.stack([np.interp(grid, s, v) for s, v in series])


def _by_method(runs: Sequence[Run]) -> dict[str, list[Run]]:
    out: dict[str, list[Run]] = {}
    for run in runs:
        out.setdefault(run.method, []).append(run)
    return out


def short_names(methods: Sequence[str]) -> dict[str, str]:
    """A short legend name per method: its algo (the first word of the override string) where
    that is unique among ``methods``, else the algo numbered in sorted order (``drlr 1``,
    ``drlr 2``). ``report.md`` maps them back to the full override strings."""
    ordered = sorted(set(methods))
    algos = [m.split()[0] if m.split() else m for m in ordered]
    out, seen = {}, {}
    for method, algo in zip(ordered, algos, strict=True):
        if algos.count(algo) == 1:
            out[method] = algo
        else:
            seen[algo] = seen.get(algo, 0) + 1
            out[method] = f"{algo} {seen[algo]}"
    return out


def _legend(fig, axes) -> None:
    """One legend for the figure, right of the panels (not over the curves): each label once."""
    from matplotlib.lines import Line2D

    handles: dict[str, object] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label in handles:
                continue
            marker = handle.get_marker()
            drawn = marker not in (None, "", "None", " ")
            # a solid line per method whatever panel drew it first (the titles say what dashed is)
            handles[label] = Line2D(
                [],
                [],
                color=handle.get_color(),
                marker=marker if drawn else None,
                markersize=handle.get_markersize(),
                markerfacecolor=handle.get_markerfacecolor(),
                linestyle="None" if drawn else "-",
            )
    fig.subplots_adjust(right=LEGEND_LEFT - 0.02)
    if handles:
        fig.legend(
            list(handles.values()),
            list(handles),
            loc="center left",
            bbox_to_anchor=(LEGEND_LEFT, 0.5),
            fontsize=8,
            frameon=False,
        )


def colours_of(methods: Sequence[str]) -> dict[str, str]:
    """A colour per method: eight strong ones, or Matplotlib's 20 of ``tab20`` for more methods,
    so that no two methods of a study share one (up to 20)."""
    cycle = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#7f7f7f"]
    if len(set(methods)) > len(cycle):
        from matplotlib import colors

        cycle = [colors.to_hex(c) for c in _plt().get_cmap("tab20").colors]
    return {m: cycle[i % len(cycle)] for i, m in enumerate(sorted(methods))}


def _band(ax, runs: Sequence[Run], name: str, colour: str, label: str, style: str = "-") -> None:
    data = aligned(runs, name)
    if data is None:
        return
    grid, values = data
    mean, lo, hi = bootstrap_band(values)
    ax.plot(grid, mean, style, color=colour, label=f"{label} (n={values.shape[0]})")
    ax.fill_between(grid, lo, hi, color=colour, alpha=0.15, linewidth=0)


def _finish(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    _plt().close(fig)
    return path


def _panels(
    runs: Sequence[Run],
    short: dict[str, str] | None = None,
    colours: dict[str, str] | None = None,
):
    """A 2 x 2 figure, the runs grouped by method, a colour (``colours``, else
    :func:`colours_of` these runs) and a legend name per method (``short``, else
    :func:`short_names` of these runs)."""
    fig, axes = _plt().subplots(2, 2, figsize=FIGSIZE, dpi=DPI)
    groups = _by_method(runs)
    return fig, axes, groups, colours or colours_of(groups), short or short_names(list(groups))


def learning_curves(
    task: str,
    runs: Sequence[Run],
    path: Path,
    short: dict[str, str] | None = None,
    colours: dict[str, str] | None = None,
    title: str | None = None,
) -> Path:
    """``short``, ``colours``: legend names and colours by method (default :func:`short_names`
    and :func:`colours_of` these runs); ``title``: what the figure shows (default the task)."""
    fig, axes, groups, colours, short = _panels(runs, short, colours)
    for ax, (name, panel) in zip(axes.flat, CURVES, strict=True):
        for method, group in sorted(groups.items()):
            _band(ax, group, name, colours[method], short[method])
        if "hybrid" in name:  # the reference alone, evaluated before RL starts (frame 0)
            _reference_markers(ax, runs, name.rsplit("/", 1)[1])
        ax.set_title(panel, fontsize=10)
        ax.set_xlabel("env frames")
        ax.grid(alpha=0.3)
        if "success" in name:
            ax.set_ylim(-0.05, 1.05)
        if not ax.lines:  # no method here acts with a selector (e.g. SAC, RLPD)
            ax.text(
                0.5,
                0.5,
                "no run has this curve",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="0.4",
            )
    fig.suptitle(f"{title or task}: mean over seeds, 95 % bootstrap band")
    fig.tight_layout(rect=(0, 0, LEGEND_LEFT, 1))
    _legend(fig, axes.flat)
    return _finish(fig, path)


def sample_efficiency(
    runs: Sequence[Run],
    path: Path,
    threshold: float,
    metric: str = "eval/rl/success",
    short: dict[str, str] | None = None,
) -> Path:
    plt = _plt()
    short = short or short_names([r.method for r in runs])
    tasks = sorted({r.task for r in runs})
    fig, axes = plt.subplots(1, max(1, len(tasks)), figsize=FIGSIZE, dpi=DPI, squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=False):
        groups = _by_method([r for r in runs if r.task == task])
        for row, (_method, group) in enumerate(sorted(groups.items())):
            for k, run in enumerate(sorted(group, key=lambda r: r.seed)):
                hit = first_reaching(*run.series(metric), threshold)
                y = row + (k - (len(group) - 1) / 2) * 0.12
                if hit is None:
                    ax.plot(run.frames_done() or run.total_frames, y, "o", mfc="none", color="grey")
                else:
                    ax.plot(hit, y, "o", color="black")
        ax.set_yticks(range(len(groups)), [short[m] for m in sorted(groups)])
        ax.set_ylim(-0.7, len(groups) - 0.3)
        ax.set_xlim(left=0)
        ax.set_xlabel(f"env frames until {metric} >= {threshold}")
        ax.set_title(task, fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(
        "Sample efficiency: one dot per seed; hollow = not reached within the run (censored)"
    )
    fig.tight_layout()
    return _finish(fig, path)


def diagnostics(
    task: str,
    runs: Sequence[Run],
    path: Path,
    short: dict[str, str] | None = None,
    colours: dict[str, str] | None = None,
    title: str | None = None,
) -> Path:
    """The paper's diagnostics; ``short``, ``colours``, ``title`` as in :func:`learning_curves`."""
    fig, axes, groups, colours, short = _panels(runs, short, colours)
    for ax, (names, panel) in zip(axes.flat, DIAGNOSTICS, strict=True):
        for method, group in sorted(groups.items()):
            for name, style in zip(names, ("-", "--"), strict=False):
                _band(ax, group, name, colours[method], short[method], style)
        ax.set_title(panel, fontsize=10)
        ax.set_xlabel("env frames")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title or task}: diagnostics, mean over seeds, 95 % bootstrap band")
    fig.tight_layout(rect=(0, 0, LEGEND_LEFT, 1))
    _legend(fig, axes.flat)
    return _finish(fig, path)
