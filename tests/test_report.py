"""`drlr report`: statistics checked by hand on fixture runs, figures, pending cells, export."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import yaml

from drlr.cli import main
from drlr.report.runs import load_runs
from drlr.report.stats import estimate, first_reaching, probability_of_improvement

STEPS = [1000, 2000, 3000, 4000]
COSTS = {"drlr": {"utd": 1, "num_qvalue_nets": 2}, "ibrl": {"utd": 5, "num_qvalue_nets": 5}}


def make_run(
    root: Path,
    name: str,
    algo: str,
    seed: int,
    rl_return: float,
    rl_success: list[float],
    hybrid_return: float = 50.0,
    fps: float = 20.0,
    complete: bool = True,
    ref_return: float | None = None,
) -> Path:
    run = root / name
    config = {
        "seed": seed,
        "total_frames": STEPS[-1],
        "env": {"name": "bucket_loading", "reward": "sparse"},
        "algo": {"name": algo, **COSTS[algo]},
        "eval": {"interval": 1000, "episodes": 5},
    }
    scalars = {
        "eval/rl/return": [rl_return - 3, rl_return - 2, rl_return - 1, rl_return],
        "eval/rl/success": rl_success,
        "eval/hybrid/return": [hybrid_return] * 4,
        "eval/hybrid/success": [1.0] * 4,
        "acting/ref_selected": [0.9, 0.7, 0.5, 0.3],
        "bootstrap_ref_selected": [1.0, 0.8, 0.6, 0.4],
        "bootstrap_q_ref": [1.0, 2.0, 3.0, 4.0],
        "bootstrap_q_rl": [0.5, 1.5, 2.5, 4.5],
        "eval/rl/q_return_bias": [3.0, 2.0, 1.0, 0.5],
        "demo_mahalanobis": [5.0, 4.0, 3.0, 2.0],
        "train/fps": [fps] * 4,
    }
    for key, values in scalars.items():
        path = run / "metrics" / "scalars" / f"{key}.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as f:
            csv.writer(f).writerows(zip(STEPS, values, strict=True))
    if ref_return is not None:  # the reference alone, evaluated once before RL starts
        path = run / "metrics" / "scalars" / "ref" / "return.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"0,{ref_return}\n")
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    if complete:
        ckpt = run / "checkpoints" / f"ckpt-{STEPS[-1]}"
        ckpt.mkdir(parents=True)
        (ckpt / "state.pt").write_bytes(b"")
        (run / "checkpoints" / "latest").write_text(ckpt.name)
    return run


@pytest.fixture
def study(tmp_path: Path) -> Path:
    """drlr: final RL returns 0, 0, 1, 1 (seed 10 reaches success 0.8 at 3,000 frames);
    ibrl: 0, 1, 2, 3, 100 (never succeeds); one drlr cell of the sweep not run yet."""
    sweep = tmp_path / "sweep"
    cells = []
    for seed, ret in zip((10, 11, 12, 13), (0.0, 0.0, 1.0, 1.0), strict=True):
        success = [0.0, 0.6, 0.8, 1.0] if seed == 10 else [0.0, 0.0, 0.2, 0.4]
        make_run(sweep, f"drlr-{seed}", "drlr", seed, ret, success, fps=20.0, ref_return=seed + 50)
        cells.append({"name": f"drlr-{seed}", "overrides": ["algo=drlr", f"seed={seed}"]})
    for seed, ret in zip((10, 11, 12, 13, 14), (0.0, 1.0, 2.0, 3.0, 100.0), strict=True):
        make_run(sweep, f"ibrl-{seed}", "ibrl", seed, ret, [0.0] * 4, hybrid_return=40.0, fps=5.0)
        cells.append({"name": f"ibrl-{seed}", "overrides": ["algo=ibrl", f"seed={seed}"]})
    cells.append({"name": "drlr-14", "overrides": ["algo=drlr", "seed=14"]})
    cells.append({"name": "drlr_td3-10", "overrides": ["algo=drlr_td3", "seed=10"]})
    record = {"common": ["env=bucket_loading", "total_frames=4000"], "cells": cells}
    (sweep / "sweep.yaml").write_text(yaml.safe_dump(record))
    return sweep


def test_mean_iqm_and_ci_by_hand():
    four = estimate(np.array([0.0, 0.0, 1.0, 1.0]))
    assert four.mean == 0.5 and four.iqm == 0.5  # IQM: the middle two of four runs
    # P(mean of a resample = 0) = P(= 1) = 1/16 > 2.5 %: the 95 % interval is the full range
    assert four.mean_ci == (0.0, 1.0)
    five = estimate(np.array([0.0, 1.0, 2.0, 3.0, 100.0]))
    assert five.mean == pytest.approx(21.2) and five.iqm == pytest.approx(2.0)  # trims 0 and 100
    assert 0.0 <= five.mean_ci[0] < 21.2 < five.mean_ci[1] <= 100.0
    same = estimate(np.array([7.0, 7.0, 7.0]))
    assert same.mean_ci == (7.0, 7.0) and same.iqm_ci == (7.0, 7.0)
    # 20 pairs: the two zeros tie one zero (0.5 each), the two ones beat a zero and tie a one
    p, (lo, hi) = probability_of_improvement(
        np.array([0, 0, 1, 1.0]), np.array([0, 1, 2, 3, 100.0])
    )
    assert p == pytest.approx(0.2) and 0.0 <= lo <= 0.2 <= hi <= 1.0
    assert first_reaching(np.array(STEPS), np.array([0.0, 0.6, 0.8, 1.0]), 0.8) == 3000
    assert first_reaching(np.array(STEPS), np.zeros(4), 0.8) is None


def test_report_tables_figures_and_pending_cells(study: Path, tmp_path: Path):
    out = tmp_path / "report"
    assert main(["report", str(study), f"out={out}", "export=true"]) == 0
    text = (out / "report.md").read_text()
    rows = {
        line.split("|")[2].strip(): line
        for line in text.splitlines()
        if "| bucket_loading (sparse) |" in line
    }
    drlr_row = next(line for line in text.splitlines() if "| drlr (Ours_SAC) | 4 |" in line)
    assert "| 0.5 [0, 1] | 0.5 [0, 1] | 50 [50, 50] |" in drlr_row and drlr_row.endswith("| 81.8 |")
    assert "| 50 [50, 50] | 61.5 [60.5, 62.5] | 81.8 |" in drlr_row  # the reference alone: 60-63
    ibrl_row = next(line for line in text.splitlines() if "| ibrl (IBRL_TD3) | 5 |" in line)
    assert "| 21.2 [" in ibrl_row and "| 2 [" in ibrl_row and ibrl_row.endswith("| - | 71.7 |")
    assert rows  # the task label includes the reward kind
    assert "| bucket_loading (sparse) | drlr | 1 of 4 | 10: 3,000; 11: > 4,000;" in text
    assert "| bucket_loading (sparse) | drlr vs ibrl | rl | 0.20 [" in text
    # the last 3 evaluations: drlr's returns ret-2, ret-1, ret -> ret - 1 = -1, -1, 0, 0; its
    # success: seed 10's 0.6, 0.8, 1.0 -> 0.8, the other seeds' 0, 0.2, 0.4 -> 0.2
    steady = text[text.index("## Mean of the last 3 evaluations") : text.index("## Sample")]
    assert "| drlr (Ours_SAC) | 4 | -0.5 [-1, 0] | -0.5 [-1, 0] | 50 [50, 50] |" in steady
    assert "| drlr (Ours_SAC) | 4 | 0.35 [0.2, 0.65] |" in steady
    # hybrid 50 minus rl 0, 0, 1, 1: gap 50, 50, 49, 49 -> mean 49.5
    assert "| bucket_loading (sparse) | drlr | 4 | 49.5 [49, 50] |" in text
    # the pending cell: 4,000 frames at the drlr runs' 20 frames/s = 200 s = 0.06 core-hours
    assert "| bucket_loading (sparse) | drlr | 14 | 4,000 | 0.06 (20.0 frames/s) |" in text
    # no drlr_td3 run yet: the runs with its update cost (UTD 5, 5 critics: ibrl) give 5 frames/s
    assert "| bucket_loading (sparse) | drlr_td3 | 10 | 4,000 | 0.22 (5.0 frames/s) |" in text
    for name in (
        "curves-bucket_loading_sparse.png",
        "sample_efficiency.png",
        "diagnostics-bucket_loading_sparse.png",
    ):
        image = plt.imread(out / name)
        assert image.shape[:2] == (800, 1200), name
        ink = (image[..., :3] < 0.9).any(axis=-1).mean()
        assert 0.01 < ink < 0.9, f"{name}: {ink:.3f} of the pixels drawn"
    summary = list(csv.DictReader(open(out / "summary.csv")))
    assert len(summary) == 9 and {r["method"] for r in summary} == {"drlr", "ibrl"}
    seed10 = next(r for r in summary if r["method"] == "drlr" and r["seed"] == "10")
    assert float(seed10["eval/rl/success_last3"]) == 0.8
    assert float(seed10["eval/rl/return_last3"]) == -1.0
    # the exported small files give the same report
    runs, _ = load_runs([out / "runs"])
    assert len(runs) == 9 and all(r.complete for r in runs)
    assert not list((out / "runs").rglob("state.pt"))
    again = tmp_path / "again"
    assert main(["report", str(out / "runs"), f"out={again}"]) == 0
    again_text = (again / "report.md").read_text()
    assert (
        drlr_row in again_text and "| bucket_loading (sparse) | drlr | 14 | 4,000 |" in again_text
    )


@pytest.mark.parametrize(
    "args, needle",
    [
        ([], "name at least one"),
        (["{tmp}", "colour=red"], "unknown key 'colour'"),
        (["{tmp}/nope"], "not a directory"),
        (["{tmp}"], "holds no run"),
        (["{tmp}", "threshold=high"], None),
    ],
)
def test_bad_report_input_is_one_line(tmp_path, capsys, args, needle):
    args = [a.format(tmp=tmp_path) for a in args]
    if needle is None:
        make_run(tmp_path, "r", "drlr", 0, 1.0, [0.0] * 4)
        needle = "threshold='high'"
    assert main(["report", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_method_labels_keep_swept_algo_keys():
    from drlr.report.runs import method_label

    cell = ["env=open_drawer", "env.reward=sparse", "algo=drlr", "algo.bc_weight=1", "seed=10"]
    assert method_label("drlr", cell) == "drlr bc_weight=1"
    assert method_label("ibrl", ["env=bucket_loading", "algo=ibrl", "seed=11"]) == "ibrl"
    from drlr.report.runs import label_overrides

    common = ["total_frames=10000", "algo.utd=5", "eval.episodes=5"]
    assert method_label("drlr", label_overrides(common, cell)) == "drlr utd=5 bc_weight=1"


@pytest.mark.parametrize(
    "overrides, label",
    [
        ([], "drlr"),
        (["algo.pi_episodes=0.5"], "drlr pi_episodes=0.5"),
        (
            ["algo.bc_weight=2", "algo.actor_net.hidden=[64,64]", "ref=td3bc", "ref.steps=100"],
            "drlr bc_weight=2 actor_net.hidden=[64, 64] ref=td3bc ref.steps=100",
        ),
    ],
)
def test_a_run_outside_a_sweep_is_labelled_by_what_differs_from_its_algo(
    tmp_path, overrides, label
):
    """A plain `drlr train` run has no sweep record: its method label comes from its config."""
    from omegaconf import OmegaConf

    from drlr.config import compose
    from drlr.report.runs import read_run

    cfg = compose(["env=open_drawer_sparse", "algo=drlr", "seed=13", *overrides])
    OmegaConf.save(cfg, tmp_path / "config.yaml")
    run = read_run(tmp_path)
    assert (run.task, run.method, run.seed) == ("open_drawer (sparse)", label, 13)


def test_a_run_of_an_algo_no_config_names_keeps_its_name(tmp_path):
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"algo": {"name": "mine", "utd": 3}}))
    from drlr.report.runs import read_run

    assert read_run(tmp_path).method == "mine"


def test_exported_runs_under_results_are_not_git_ignored():
    """A study's `runs/` export is committed with its report; only the top-level `runs/` is not."""
    import shutil
    import subprocess

    root = Path(__file__).resolve().parents[1]
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    paths = [
        "results/study9/runs/bucket_loading-drlr-s10/metrics/scalars/eval/rl/return.csv",
        "results/study9/rlpd/runs/open_drawer/config.yaml",
        "runs/bucket_loading-drlr-s10-20260101-000000/config.yaml",
    ]
    done = subprocess.run(
        ["git", "check-ignore", "--no-index", *paths], cwd=root, capture_output=True, text=True
    )
    assert done.stdout.split() == [paths[2]]


def test_curves_say_when_no_run_has_a_hybrid(tmp_path, monkeypatch):
    """SAC or RLPD alone: the hybrid panels say that no run has the curve instead of staying blank."""
    from drlr.report import figures as report_figures

    run = make_run(tmp_path / "runs", "drlr-10", "drlr", 10, 1.0, [0.0] * 4)
    for path in (run / "metrics" / "scalars" / "eval" / "hybrid").glob("*.csv"):
        path.unlink()
    runs, _ = load_runs([tmp_path / "runs"])
    figures = []
    monkeypatch.setattr(report_figures, "_finish", lambda fig, path: figures.append(fig) or path)
    report_figures.learning_curves("bucket_loading", runs, tmp_path / "curves.png")
    texts = [[t.get_text() for t in ax.texts] for ax in figures[0].axes]
    assert texts == [[], ["no run has this curve"], [], ["no run has this curve"]]
    plt.close(figures[0])


def test_short_names_number_the_methods_that_share_an_algo():
    from drlr.report.figures import short_names

    methods = ["ibrl", "drlr bc_weight=0 demos_in_critic=False", "drlr"]
    assert short_names(methods) == {
        "drlr": "drlr 1",
        "drlr bc_weight=0 demos_in_critic=False": "drlr 2",
        "ibrl": "ibrl",
    }


def test_curves_keep_the_legend_off_the_panels_and_mark_the_reference_once(tmp_path, monkeypatch):
    from drlr.report import figures as report_figures

    for seed in (10, 11):
        for algo in ("drlr", "ibrl"):
            run = make_run(tmp_path / "runs", f"{algo}-{seed}", algo, seed, 1.0, [0.0] * 4)
            for metric, value in (("return", 40.0 + seed), ("success", 1.0)):
                path = run / "metrics" / "scalars" / "ref" / f"{metric}.csv"
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(f"0,{value}\n")
    runs, _ = load_runs([tmp_path / "runs"])
    figures = []
    monkeypatch.setattr(report_figures, "_finish", lambda fig, path: figures.append(fig) or path)
    report_figures.learning_curves("bucket_loading", runs, tmp_path / "curves.png")
    fig = figures[0]
    assert all(ax.get_legend() is None for ax in fig.axes)  # no legend over the curves
    assert max(ax.get_position().x1 for ax in fig.axes) <= report_figures.LEGEND_LEFT
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["drlr (n=2)", "ibrl (n=2)", "reference alone (mean of 4 runs)"]
    for ax in fig.axes[1::2]:  # the hybrid panels: one marker, the mean over every run
        (marker,) = [line for line in ax.lines if line.get_marker() == "x"]
        assert marker.get_ydata()[0] == pytest.approx(50.5 if ax is fig.axes[1] else 1.0)
    plt.close(fig)


def test_curves_mark_each_reference_the_runs_start_from(tmp_path, monkeypatch):
    """A demo-quality study: two references (BC on two demo sets), each shared by two algos and
    two seeds. The hybrid panels get one marker per reference, at its own mean, not one mean of
    all four; the legend names each once."""
    from drlr.report import figures as report_figures

    for demos, base in (("demos/expert", 40.0), ("demos/noisy", 10.0)):
        for seed in (10, 11):
            for algo in ("drlr", "ibrl"):
                name = f"{algo}-{demos.split('/')[1]}-{seed}"
                run = make_run(tmp_path / "runs", name, algo, seed, 1.0, [0.0] * 4)
                config = yaml.safe_load((run / "config.yaml").read_text())
                config |= {"ref": {"kind": "bc", "steps": 2000}, "demos": {"path": demos}}
                (run / "config.yaml").write_text(yaml.safe_dump(config))
                (run / "labels.yaml").write_text(
                    yaml.safe_dump(
                        {"task": "bucket_loading", "method": f"{algo} demos.path={demos}"}
                        | {"seed": seed, "complete": True}
                    )
                )
                for metric, value in (("return", base + seed), ("success", base / 40)):
                    path = run / "metrics" / "scalars" / "ref" / f"{metric}.csv"
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_text(f"0,{value}\n")
    runs, _ = load_runs([tmp_path / "runs"])
    assert list(report_figures.references(runs)) == ["bc on demos/expert", "bc on demos/noisy"]
    figures = []
    monkeypatch.setattr(report_figures, "_finish", lambda fig, path: figures.append(fig) or path)
    report_figures.learning_curves("bucket_loading", runs, tmp_path / "curves.png")
    fig = figures[0]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[-2:] == [
        "reference:\nbc on demos/expert (n=4)",
        "reference:\nbc on demos/noisy (n=4)",
    ]
    hybrid_return = fig.axes[1]
    marks = {line.get_label(): line.get_ydata()[0] for line in hybrid_return.lines[-2:]}
    assert marks == {labels[-2]: pytest.approx(50.5), labels[-1]: pytest.approx(20.5)}
    assert {line.get_marker() for line in hybrid_return.lines[-2:]} == {"x", "+"}
    plt.close(fig)


def test_runs_differing_only_in_reference_settings_get_numbered_reference_names(tmp_path):
    for steps in (1000, 2000):
        run = make_run(tmp_path / "runs", f"drlr-{steps}", "drlr", 10, 1.0, [0.0] * 4)
        config = yaml.safe_load((run / "config.yaml").read_text())
        config["ref"] = {"kind": "td3bc", "steps": steps}
        (run / "config.yaml").write_text(yaml.safe_dump(config))
    runs, _ = load_runs([tmp_path / "runs"])
    from drlr.report.figures import references

    groups = references(runs)
    assert sorted(groups) == ["td3bc on the task's demos #1", "td3bc on the task's demos #2"]
    assert sorted(g[0].config["ref"]["steps"] for g in groups.values()) == [1000, 2000]


def test_a_cell_counts_once_across_an_export_and_the_sweep_that_ran_it_later(
    study: Path, tmp_path: Path, capsys
):
    """An export lists drlr seed 14 as pending; a later sweep runs it: the report combining both
    has five drlr seeds and only drlr_td3 pending, and the plan read twice still counts once."""
    out = tmp_path / "first"
    assert main(["report", str(study), f"out={out}", "export=true"]) == 0
    later = tmp_path / "later"
    make_run(later, "drlr-14", "drlr", 14, 3.0, [0.0, 0.0, 0.8, 1.0])
    record = {
        "common": ["env=bucket_loading", "total_frames=4000"],
        "cells": [{"name": "drlr-14", "overrides": ["algo=drlr", "seed=14"]}],
    }
    (later / "sweep.yaml").write_text(yaml.safe_dump(record))
    plan = tmp_path / "plan"  # the two cells of the first sweep that had not run, planned again
    plan.mkdir()
    cells = [
        c
        for c in yaml.safe_load((study / "sweep.yaml").read_text())["cells"]
        if c["name"] in ("drlr-14", "drlr_td3-10")
    ]
    (plan / "sweep.yaml").write_text(yaml.safe_dump({**record, "cells": cells}))
    runs, pending = load_runs([out / "runs", later, plan])
    drlr_seeds = sorted(r.seed for r in runs if r.method == "drlr")
    assert drlr_seeds == [10, 11, 12, 13, 14] and all(r.complete for r in runs)
    assert [(p.method, p.seed) for p in pending] == [("drlr_td3", 10)]
    # the exported runs and the sweep they came from: the same cells twice is refused
    assert main(["report", str(out / "runs"), str(study), f"out={tmp_path / 'twice'}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1 and "two complete runs of bucket_loading (sparse) / drlr / seed 10" in err[0]
    )


def test_a_run_without_checkpoints_is_complete_when_its_metrics_reach_total_frames(tmp_path):
    """checkpoint.interval=0 writes no checkpoint: the last frame logged tells whether it ended."""
    for name, steps in (("ended", STEPS), ("stopped", STEPS[:-1])):
        run = make_run(tmp_path, name, "drlr", 10, 1.0, [0.0] * 4, complete=False)
        config = yaml.safe_load((run / "config.yaml").read_text())
        (run / "config.yaml").write_text(yaml.safe_dump({**config, "checkpoint": {"interval": 0}}))
        for path in (run / "metrics" / "scalars").rglob("*.csv"):
            rows = path.read_text().splitlines()[: len(steps)]
            path.write_text("\n".join(rows) + "\n")
    (ended,), _ = load_runs([tmp_path / "ended"])
    (stopped,), _ = load_runs([tmp_path / "stopped"])
    assert ended.complete and not stopped.complete
    # with checkpoints on, a run with no checkpoint is not complete whatever it logged
    make_run(tmp_path, "unsaved", "drlr", 11, 1.0, [0.0] * 4, complete=False)
    assert not any(r.complete for r in load_runs([tmp_path / "unsaved"])[0])


def test_deployed_table_reads_the_last_three_evaluations_and_the_reference(tmp_path):
    from drlr.report.deployed import deployed_table, first_at_reference, holds, wall_seconds_at

    # seed 10 reaches 0.8 at 2,000 frames and keeps it; seed 11 reaches it early and loses it
    make_run(tmp_path, "a", "drlr", 10, 10.0, [0.2, 0.8, 1.0, 0.8], fps=20.0)
    make_run(tmp_path, "b", "drlr", 11, 10.0, [1.0, 0.0, 0.0, 0.2], fps=40.0)
    for name, ref in (("a", 0.9), ("b", 0.9)):
        path = tmp_path / name / "metrics" / "scalars" / "ref" / "success.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"0,{ref}\n")
    runs = sorted(load_runs([tmp_path])[0], key=lambda r: r.seed)
    assert [holds(r, 0.8) for r in runs] == [True, False]
    assert first_at_reference(runs[0]) == 3000 and first_at_reference(runs[1]) == 1000
    assert wall_seconds_at(runs[0], 2000) == pytest.approx(2000 / 20.0)
    assert wall_seconds_at(runs[0], 4500) is None
    table = deployed_table({"bucket": {"drlr": runs}}, 0.8)
    row = table[2]
    assert "| 1 of 2 |" in row and "| 0.40, 0.50, 0.50 |" in row
    assert "10: last [0.8, 1.0, 0.8]; >= 0.8 at 2,000 (2 min); >= ref at 3,000" in row
    assert "11: last [0.0, 0.0, 0.2]; >= 0.8 at 1,000 (0 min); >= ref at 1,000" in row


def test_the_last_three_evaluations_mean_leaves_out_a_shorter_run(tmp_path):
    from drlr.report.command import improvement_table
    from drlr.report.deployed import last_mean

    # x's last evaluation is below y's, its last three are above: the two P columns disagree
    make_run(tmp_path / "x", "a", "drlr", 10, 0.0, [0.0] * 4)
    make_run(tmp_path / "y", "b", "drlr", 10, 0.0, [0.0] * 4)
    for name, values in (("x/a", [9.0, 9.0, 9.0, 0.0]), ("y/b", [0.0, 0.0, 0.0, 1.0])):
        path = tmp_path / name / "metrics" / "scalars" / "eval" / "rl" / "return.csv"
        path.write_text("".join(f"{s},{v}\n" for s, v in zip(STEPS, values, strict=True)))
    (x,), _ = load_runs([tmp_path / "x"])
    (y,), _ = load_runs([tmp_path / "y"])
    assert last_mean(x, "eval/rl/return") == 6.0 and last_mean(y, "eval/rl/return") == 1 / 3
    assert last_mean(x, "eval/rl/return", n=5) is None  # 4 evaluations only
    table = improvement_table({"bucket": {"x": [x], "y": [y]}})
    assert "| bucket | x vs y | rl | 0.00 [0.00, 0.00] | 1.00 [1.00, 1.00] |" in table


def test_a_study_of_more_than_eight_methods_gives_each_its_own_colour():
    from drlr.report.figures import colours_of

    methods = [f"drlr bc_weight={w}" for w in range(12)]
    assert len(set(colours_of(methods).values())) == 12
    assert len(set(colours_of(methods[:8]).values())) == 8


def test_the_counted_improvement_is_rliables_metric_on_ties_and_several_tasks():
    """drlr's P(X > Y) per resample equals rliable's (Mann-Whitney U over the pairs), ties and
    identical arrays included, so the report's intervals are the same resamples' same values."""
    from rliable import metrics

    from drlr.report.stats import improvement

    rng = np.random.default_rng(3)
    for runs_x, runs_y, tasks in ((3, 3, 1), (4, 5, 1), (3, 6, 3)):
        x = rng.integers(0, 3, size=(runs_x, tasks)).astype(float)
        y = rng.integers(0, 3, size=(runs_y, tasks)).astype(float)
        assert improvement(x, y) == pytest.approx(
            metrics.probability_of_improvement(x, y), abs=1e-12
        )
    same = rng.normal(size=(3, 1))
    assert improvement(same, same) == 0.5
    assert improvement(np.array([[2.0], [2.0]]), np.array([[1.0], [2.0]])) == 0.75


def test_one_change_pairs_hold_one_factor_of_a_crossed_study_fixed():
    """Study 2's design (2 algos x 2 references x 3 demo sets): one_change keeps the pairs that
    differ in the algo (6), the reference (6) or the demo set (2 x 2 x 3 = 12)."""
    from drlr.report.pairs import changed_keys, method_pairs

    methods = [
        f"{algo} ref={ref} demos.path=demos/{demos}"
        for algo in ("drlr", "ibrl")
        for ref in ("bc", "td3bc")
        for demos in ("expert", "noisy", "mixed50")
    ]
    assert len(method_pairs(methods)) == 66
    kept = method_pairs(methods, "one_change")
    assert len(kept) == 24
    assert all(len(changed_keys(x, y)) == 1 for x, y in kept)
    assert (
        "drlr ref=bc demos.path=demos/expert",
        "drlr ref=td3bc demos.path=demos/expert",
    ) in kept
    assert (
        "drlr ref=bc demos.path=demos/expert",
        "ibrl ref=td3bc demos.path=demos/noisy",
    ) not in kept
    # a key that one label lacks is a change: drlr against drlr bc_weight=1 is one, against
    # drlr_plus bc_weight=1 two
    assert changed_keys("drlr", "drlr bc_weight=1") == ["bc_weight"]
    assert method_pairs(["drlr", "drlr bc_weight=1", "drlr_plus bc_weight=1"], "one_change") == [
        ("drlr", "drlr bc_weight=1"),
        ("drlr bc_weight=1", "drlr_plus bc_weight=1"),
    ]


def test_pairs_option_trims_the_probability_table_and_rejects_other_values(study, tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["report", str(study), f"out={out}", "pairs=one_change"]) == 0
    text = (out / "report.md").read_text()
    assert "Only pairs of methods that differ in one key" in text and "1 of 1 pairs" in text
    rows = [line for line in text.splitlines() if " vs " in line and "| X vs Y |" not in line]
    assert [row.split(" | ")[1:3] for row in rows] == [
        ["drlr vs ibrl", "rl"],
        ["drlr vs ibrl", "hybrid"],
    ]
    assert main(["report", str(study), f"out={tmp_path / 'bad'}", "pairs=some"]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "pairs='some'" in err and "all or one_change" in err
    assert not (tmp_path / "bad").exists()


def test_budget_tables_read_each_run_at_each_budget_and_count_stopped_runs_below(tmp_path):
    """budgets=[2000,4000]: every run read at its evaluation at or before each budget; a run
    stopped at 3,000 frames counts at 2,000 and not at 4,000."""
    from drlr.report.budgets import budget_lines, value_at

    for seed, ret in zip((10, 11, 12), (10.0, 20.0, 30.0), strict=True):
        make_run(tmp_path, f"drlr-{seed}", "drlr", seed, ret, [0.0, 0.2, 0.8, 1.0])
    make_run(tmp_path, "ibrl-10", "ibrl", 10, 0.0, [0.0] * 4)
    make_run(tmp_path, "ibrl-11", "ibrl", 11, 100.0, [0.0] * 4)
    stopped = make_run(tmp_path, "ibrl-12", "ibrl", 12, 40.0, [0.0] * 4, complete=False)
    for path in (stopped / "metrics" / "scalars").rglob("*.csv"):
        path.write_text("\n".join(path.read_text().splitlines()[:3]) + "\n")
    runs, _ = load_runs([tmp_path])
    by_name = {(r.method.split()[0], r.seed): r for r in runs}
    assert value_at(by_name["drlr", 10], "eval/rl/return", 2000) == 8.0  # rl_return - 2
    assert value_at(by_name["drlr", 10], "eval/rl/return", 2500) == 8.0  # the one before
    assert value_at(by_name["ibrl", 12], "eval/rl/return", 3000) == 39.0
    assert value_at(by_name["ibrl", 12], "eval/rl/return", 4000) is None  # never trained 4,000
    text = "\n".join(budget_lines(runs, [2000, 4000], {}, str))
    rows = [line for line in text.splitlines() if line.startswith("| bucket_loading")]
    ibrl = [r for r in rows if "| ibrl" in r and "vs" not in r]
    assert [r.split(" | ")[2:4] for r in ibrl] == [["2,000", "3"], ["4,000", "2"]]
    # P(drlr > ibrl) on pi's return at 2,000: drlr 8, 18, 28 against ibrl -2, 98, 38: 3 of 9 pairs
    pair = next(r for r in rows if " vs ibrl" in r and "| rl |" in r)
    assert pair.split(" | ")[3].startswith("0.33 [") and "(3 vs 3)" in pair
    assert pair.split(" | ")[4].startswith("0.50 [") and "(3 vs 2)" in pair  # 10,20,30 vs 0,100


def test_budgets_must_be_frame_counts(tmp_path, capsys):
    make_run(tmp_path, "drlr-10", "drlr", 10, 1.0, [0.0] * 4)
    assert main(["report", str(tmp_path), "budgets=[30000,abc]"]) == 2
    assert "budgets=[30000, 'abc']: use a list of positive frame counts" in capsys.readouterr().err
