"""``drlr report ... facet=<key>``: the figures once per value of one key of the method labels.

A study that crosses factors puts many methods in one panel (study 2: 2 algos x 2 references x 3
demo sets, 12 curves). ``facet=demos.path`` adds one ``curves-<task>-<key>-<value>.png`` and one
``diagnostics-<task>-<key>-<value>.png`` per value of ``demos.path`` in the method labels, each
holding only those runs, each method named by its label without the faceted key (``drlr
ref=bc``). A method keeps its short name and its colour in every facet, and each facet marks only
the references its runs start from. The overall figures stay.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from drlr import DrlrError
from drlr.files.paths import safe_name
from drlr.report.figures import colours_of, diagnostics, learning_curves, short_names
from drlr.report.pairs import label_keys
from drlr.report.runs import Run

UNSET = "unset"  # the facet of the runs whose labels do not set the key


def without_key(method: str, key: str) -> str:
    """The method label with ``key=<value>`` removed (``drlr ref=bc``)."""
    return " ".join(w for w in method.split() if w.partition("=")[0] != key)


def facet_runs(runs: Sequence[Run], key: str) -> dict[str, list[Run]]:
    """The runs by their label's value of ``key`` (:data:`UNSET` where the label lacks it)."""
    out: dict[str, list[Run]] = {}
    for run in runs:
        out.setdefault(label_keys(run.method).get(key, UNSET), []).append(run)
    return dict(sorted(out.items()))


def check_facet(key: object, methods: Sequence[str]) -> str:
    """``key`` when some method label sets it as an override, else one line naming those keys
    (the algo is not one: each facet figure already names its methods by algo)."""
    present = sorted({k for m in methods for k in label_keys(m)} - {"algo"})
    if not isinstance(key, str) or key not in present:
        raise DrlrError(
            f"facet={key!r}: no method label sets this key; the labels' keys: {', '.join(present)}"
        )
    return key


def facet_figures(task: str, runs: Sequence[Run], key: str, out: Path) -> list[Path]:
    """The curves and the diagnostics of ``task`` once per value of ``key``
    (``curves-<task>-<key>-<value>.png``, ``diagnostics-...``), names and colours shared by all;
    none where no label of the task sets ``key``."""
    groups = facet_runs(runs, key)
    if list(groups) == [UNSET]:
        return []
    methods = sorted({r.method for r in runs})
    names = facet_names(methods, key)
    colours = colours_of(list(names))
    # each label is drawn under its name without the key, in that name's colour in every facet
    short = {m: names[without_key(m, key)] for m in methods}
    colour = {m: colours[without_key(m, key)] for m in methods}
    paths = []
    for draw, kind in ((learning_curves, "curves"), (diagnostics, "diagnostics")):
        for value, group in groups.items():
            name = f"{kind}-{safe_name(task)}-{safe_name(key)}-{safe_name(value)}.png"
            paths.append(
                draw(task, group, out / name, short, colours=colour, title=f"{task}, {key}={value}")
            )
    return paths


def facet_names(methods: Sequence[str], key: str) -> dict[str, str]:
    """The facet figures' legend names: each label without ``key`` -> its short name."""
    return short_names([without_key(m, key) for m in methods])


def facet_lines(runs: Sequence[Run], key: str | None) -> list[str]:
    """``report.md``'s lines on the facet figures: what they split and the names they use."""
    if key is None:
        return []
    names = facet_names(sorted({r.method for r in runs}), key)
    return [
        f"The figures named `-{safe_name(key)}-<value>` hold the runs of one value of `{key}` "
        f"(`facet={key}`; `{UNSET}`: the labels without it), each method named by its label "
        f"without `{key}`:",
        "",
        "| short name | method (overrides) |",
        "|---|---|",
        *[f"| {name} | `{label}` |" for label, name in sorted(names.items(), key=lambda x: x[1])],
        "",
    ]
