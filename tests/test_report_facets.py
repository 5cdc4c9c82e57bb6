"""`drlr report facet=<key>`: a crossed study's figures once per value of one label key, and one
reference marker per reference where a run is relabelled as trained on a copy of its data."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pytest
import yaml
from test_report import make_run

from drlr.cli import main
from drlr.report import figures as report_figures
from drlr.report.facets import facet_figures, facet_runs, without_key
from drlr.report.runs import load_runs

# (algo, ref kind, demos.path in the label, demos.path in the config, the reference alone's return)
CELLS = [
    ("drlr", "bc", "demos/expert", "demos/expert", 40.0),
    ("drlr", "td3bc", "demos/expert", "demos/expert", 10.0),
    ("ibrl", "bc", "demos/expert", "demos/expert", 40.0),
    ("drlr", "bc", "demos/noisy", "demos/noisy", 30.0),
    # a cell of another sweep on the task's shipped demos, which demos/noisy copies, relabelled
    ("ibrl", "bc", "demos/noisy", None, 30.0),
]


def write_study(root: Path) -> Path:
    """Two seeds of each cell, each with labels.yaml as `drlr report export=true` writes them."""
    for algo, kind, label_demos, config_demos, ref in CELLS:
        for seed in (10, 11):
            method = f"{algo} ref={kind} demos.path={label_demos}"
            run = make_run(
                root,
                f"{method.replace(' ', '_').replace('/', '_')}-{seed}",
                algo,
                seed,
                1.0,
                [0.0] * 4,
            )
            config = yaml.safe_load((run / "config.yaml").read_text())
            config |= {"ref": {"kind": kind}, "demos": {"path": config_demos}}
            (run / "config.yaml").write_text(yaml.safe_dump(config))
            labels = {"task": "bucket_loading", "method": method, "seed": seed, "complete": True}
            (run / "labels.yaml").write_text(yaml.safe_dump(labels))
            for metric, value in (("return", ref + seed), ("success", ref / 40)):
                path = run / "metrics" / "scalars" / "ref" / f"{metric}.csv"
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(f"0,{value}\n")
    return root


def test_a_relabelled_run_shares_the_marker_of_the_data_its_label_names(tmp_path):
    runs, _ = load_runs([write_study(tmp_path / "runs")])
    groups = report_figures.references(runs)
    assert sorted(groups) == ["bc on demos/expert", "bc on demos/noisy", "td3bc on demos/expert"]
    assert len(groups["bc on demos/noisy"]) == 4  # the relabelled cell's config says null


def test_facets_split_the_runs_by_one_key_and_name_methods_without_it(tmp_path):
    runs, _ = load_runs([write_study(tmp_path / "runs")])
    groups = facet_runs(runs, "demos.path")
    assert {v: sorted({r.method for r in g}) for v, g in groups.items()} == {
        "demos/expert": [
            "drlr ref=bc demos.path=demos/expert",
            "drlr ref=td3bc demos.path=demos/expert",
            "ibrl ref=bc demos.path=demos/expert",
        ],
        "demos/noisy": ["drlr ref=bc demos.path=demos/noisy", "ibrl ref=bc demos.path=demos/noisy"],
    }
    assert without_key("drlr ref=bc demos.path=demos/noisy", "demos.path") == "drlr ref=bc"
    assert sorted(facet_runs(runs, "ref")) == ["bc", "td3bc"]


def test_facet_figures_keep_each_methods_name_and_colour_and_their_own_references(
    tmp_path, monkeypatch
):
    runs, _ = load_runs([write_study(tmp_path / "runs")])
    drawn = []
    monkeypatch.setattr(report_figures, "_finish", lambda fig, path: drawn.append(fig) or path)
    paths = facet_figures("bucket_loading", runs, "demos.path", tmp_path)
    assert [p.name for p in paths] == [
        "curves-bucket_loading-demos.path-demos_expert.png",
        "curves-bucket_loading-demos.path-demos_noisy.png",
        "diagnostics-bucket_loading-demos.path-demos_expert.png",
        "diagnostics-bucket_loading-demos.path-demos_noisy.png",
    ]
    expert, noisy = drawn[:2]
    for fig, value in zip(drawn, ("expert", "noisy", "expert", "noisy"), strict=True):
        assert fig._suptitle.get_text().startswith(f"bucket_loading, demos.path=demos/{value}:")

    def legend(fig):
        return [t.get_text() for t in fig.legends[0].get_texts()]

    assert legend(expert) == [
        "drlr 1 (n=2)",
        "drlr 2 (n=2)",
        "ibrl (n=2)",
        "reference:\nbc on demos/expert (n=4)",
        "reference:\ntd3bc on demos/expert (n=2)",
    ]
    assert legend(noisy) == ["drlr 1 (n=2)", "ibrl (n=2)", "reference alone (mean of 4 runs)"]

    def colours(fig):
        return {line.get_label(): line.get_color() for line in fig.axes[0].lines}

    assert colours(expert)["drlr 1 (n=2)"] == colours(noisy)["drlr 1 (n=2)"]
    assert colours(expert)["ibrl (n=2)"] == colours(noisy)["ibrl (n=2)"]
    assert len(set(colours(expert).values())) == 3
    (mark,) = [line for line in noisy.axes[1].lines if line.get_marker() == "x"]
    assert mark.get_ydata()[0] == pytest.approx(40.5)  # 30 + mean seed, over all four noisy runs
    for fig in drawn:
        plt.close(fig)


def test_report_facet_option_writes_the_figures_and_names_them(tmp_path, capsys):
    runs = write_study(tmp_path / "runs")
    out = tmp_path / "report"
    assert main(["report", str(runs), f"out={out}", "facet=demos.path"]) == 0
    assert (out / "curves-bucket_loading.png").is_file()  # the overall figure stays
    for value in ("demos_expert", "demos_noisy"):
        for kind in ("curves", "diagnostics"):
            assert (out / f"{kind}-bucket_loading-demos.path-{value}.png").is_file()
    text = (out / "report.md").read_text()
    assert "(`facet=demos.path`" in text
    assert "| drlr 2 | `drlr ref=td3bc` |" in text
    assert (
        "![curves-bucket_loading-demos.path-demos_noisy](curves-bucket_loading-demos.path-demos_noisy.png)"
        in text
    )

    assert main(["report", str(runs), f"out={tmp_path / 'bad'}", "facet=demos"]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "facet='demos'" in err and "the labels' keys: demos.path, ref" in err
    assert not (tmp_path / "bad").exists()
