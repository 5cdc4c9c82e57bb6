"""``drlr bench``: a tiny real run (floor + drlr's SAC loop, pinned subprocesses), every registered
algorithm's floor, the floors' command lines, the summary maths and the probe's self-time
accounting. The floors' own maths: ``tests/test_bench_floors.py``."""

from __future__ import annotations

import json
import os
import re
import time

import pytest

from drlr import DrlrError
from drlr.bench import FLOORS, PARTS, LoopProbe, floor_of, format_tables, make_plan, summarise
from drlr.bench.overrides import algo_overrides
from drlr.bench.plan import drlr_job, floor_job
from drlr.cli import main
from drlr.losses import ALGORITHMS


def _spin(seconds: float) -> None:
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass


def test_bench_runs_floor_and_drlr_and_prints_ratio(tmp_path, capsys):
    affinity = os.sched_getaffinity(0)
    core = min(affinity)
    out = tmp_path / "bench.json"
    args = ["bench", "env=pendulum", "algos=sac", "frames=10", "rounds=1", f"cores={core}"]
    assert main([*args, f"out={out}"]) == 0
    assert os.sched_getaffinity(0) == affinity  # the caller's process is not left pinned
    text = capsys.readouterr().out
    header = "| env | program | env steps/s | CPU ms per env step | vs floor | vs floor (CPU) |"
    assert header in text
    floor_row = re.search(
        r"\| pendulum \| floor_sac \| ([\d.]+) \| ([\d.]+) \| 1\.00 \| 1\.00 \|", text
    )
    sac_row = re.search(
        r"\| pendulum \| sac \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|", text
    )
    assert floor_row and sac_row, text
    ratio = float(sac_row.group(3))
    assert ratio == pytest.approx(float(sac_row.group(1)) / float(floor_row.group(1)), abs=0.01)
    cpu_ratio = float(floor_row.group(2)) / float(sac_row.group(2))
    assert float(sac_row.group(4)) == pytest.approx(cpu_ratio, abs=0.01)
    for part in PARTS:
        assert re.search(rf"^\| {part} \|", text, re.M), part
    summary = {r["program"]: r for r in json.loads(out.read_text())["summary"]}
    sac = summary["sac"]
    assert sac["rounds"] == 1 and sac["steps_per_s"] > 0
    # drlr's parts are measured from outside: the learner's pieces are all seen, and they add up
    for part in ("acting", "env", "replay", "loss_forward", "backward", "optimiser"):
        assert sac["parts_ms"][part] > 0, part
    assert sum(sac["parts_ms"].values()) == pytest.approx(sac["cpu_ms_per_step"], rel=0.02)


def test_bench_rejects_an_unknown_algo(capsys):
    assert main(["bench", "algos=nope"]) == 2
    assert "unknown algo 'nope'" in capsys.readouterr().err


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_every_registered_algorithm_has_a_floor(algo):
    assert floor_of(algo) in FLOORS


def test_floors_follow_the_loss_family_and_the_reference():
    """SAC losses without / with a reference policy, TD3 losses without / with one."""
    expected = {
        "sac": "floor_sac",
        "rlpd": "floor_sac",
        "drlr": "floor_drlr",
        "drlr_qfilter": "floor_drlr",
        "ibrl_sac": "floor_drlr",
        "td3": "floor_td3",
        "ibrl": "floor_ibrl",
        "drlr_td3": "floor_ibrl",
    }
    assert {a: floor_of(a) for a in expected} == expected


def test_floor_drlr_gets_the_demos_and_the_reference_shape_drlr_train_builds(tmp_path):
    opts = {"env": "open_drawer", "algos": "drlr", "frames": 400, "rounds": 1, "warmup": None}
    plan = make_plan({**opts, "cores": None, "seed": 0, "ref_steps": None}, tmp_path)
    job = floor_job(plan, "open_drawer", "floor_drlr", {"demo_path": "/demos"})
    cmd = job.command
    assert cmd[1:3] == ["-m", "drlr.bench.floors.drlr"]
    arg = lambda name: cmd[cmd.index(name) + 1]  # noqa: E731
    assert arg("--demos") == "/demos" and arg("--round-frames") == "200"
    ref = json.loads(arg("--ref-json"))
    assert ref["ensemble"] == 5 and ref["net"]["hidden"] == [256, 256]  # the drawer's BC ensemble
    algo = json.loads(arg("--algo-json"))
    assert (algo["name"], algo["batch_size"], algo["demo_batch_size"]) == ("drlr", 128, 128)
    assert (algo["alpha_init"], algo["fixed_alpha"]) == (0.1, False)  # the drawer's task defaults


def test_plan_rounds_frames_to_whole_collector_batches(tmp_path):
    opts = {
        "env": "pendulum",
        "algos": "sac,ibrl",
        "frames": 450,
        "rounds": 2,
        "warmup": 50,
        "cores": None,
        "seed": 0,
        "ref_steps": None,
    }
    plan = make_plan(opts, tmp_path)
    assert (plan.batch, plan.frames, plan.warmup) == (200, 600, 200)
    assert make_plan({**opts, "frames": 30, "warmup": None}, tmp_path).batch == 30
    with pytest.raises(DrlrError, match="cores="):
        make_plan({**opts, "cores": "99"}, tmp_path)


def test_summary_takes_medians_and_divides_by_the_algos_floor():
    def result(program, rate, cpu, rnd):
        return {
            "env": "e",
            "program": program,
            "steps_per_s": rate,
            "cpu_ms_per_step": cpu,
            "parts_ms": {"loss_forward": cpu / 2, "other": cpu / 2},
            "round": rnd,
        }

    results = [
        result("floor_drlr", 100.0, 10.0, 0),
        result("floor_drlr", 80.0, 12.0, 1),
        result("floor_drlr", 90.0, 11.0, 2),
        result("drlr", 45.0, 20.0, 0),
        result("drlr", 30.0, 30.0, 1),
        result("drlr", 60.0, 16.0, 2),
        result("ibrl", 5.0, 200.0, 0),
        result("sac", 50.0, 9.0, 0),
    ]
    rows = {r["program"]: r for r in summarise(results)}
    assert rows["floor_drlr"]["steps_per_s"] == 90.0 and rows["floor_drlr"]["vs_floor"] == 1.0
    assert rows["drlr"]["steps_per_s"] == 45.0 and rows["drlr"]["cpu_ms_per_step"] == 20.0
    assert rows["drlr"]["vs_floor"] == pytest.approx(0.5)
    assert rows["ibrl"]["vs_floor"] is None  # floor_ibrl did not run
    assert rows["sac"]["vs_floor"] is None  # nor floor_sac: sac is not divided by floor_drlr
    table = format_tables(list(rows.values()))
    assert rows["drlr"]["cpu_vs_floor"] == pytest.approx(11.0 / 20.0)
    assert "| e | drlr | 45.0 | 20.00 | 0.50 | 0.55 |" in table
    assert "| e | ibrl | 5.0 | 200.00 | - | - |" in table


def test_probe_counts_nested_parts_as_self_time():
    probe = LoopProbe()
    probe.enter("collector")
    _spin(0.02)
    probe.enter("acting")
    _spin(0.03)
    probe.exit()
    _spin(0.01)
    probe.exit()
    assert probe.total["acting"] == pytest.approx(0.03, abs=0.005)
    assert probe.total["collector"] == pytest.approx(0.03, abs=0.005)


def test_an_algo_variant_is_timed_with_its_settings_against_the_algos_floor(tmp_path):
    """``algos=drlr,drlr:rule=...`` times two settings of one algo side by side: the variant's
    run gets its settings as ``algo.*`` overrides and is divided by the algo's floor."""
    variant = "drlr:rule=drlr_nearest:metric=mahalanobis"
    opts = {"env": "open_drawer", "algos": f"drlr,{variant}", "frames": 200, "rounds": 1}
    plan = make_plan(
        {**opts, "warmup": None, "cores": None, "seed": 0, "ref_steps": None}, tmp_path
    )
    assert plan.algos == ["drlr", variant] and floor_of(variant) == "floor_drlr"
    job = drlr_job(plan, "open_drawer", variant, {"reference": "/ref.pt"})
    spec = json.loads(job.command[-1])
    assert job.program == variant
    assert spec["overrides"][1:4] == [
        "algo=drlr",
        "algo.rule=drlr_nearest",
        "algo.metric=mahalanobis",
    ]
    assert "reference.checkpoint=/ref.pt" in spec["overrides"]
    assert ":" not in spec["run_root"] and "=" not in spec["run_root"]
    assert (
        algo_overrides("drlr:+critic_net.layer_norm=true")[1] == "+algo.critic_net.layer_norm=true"
    )
    rows = {
        r["program"]: r
        for r in summarise(
            [
                {
                    "env": "e",
                    "program": p,
                    "steps_per_s": v,
                    "cpu_ms_per_step": 10.0,
                    "parts_ms": {},
                }
                for p, v in (("floor_drlr", 100.0), (variant, 40.0))
            ]
        )
    }
    assert rows[variant]["vs_floor"] == pytest.approx(0.4)


@pytest.mark.parametrize(
    "program, message",
    [
        ("drlr:rule", "is not an algo or a variant of one"),
        ("drlr:rule=bogus", "algo.rule='bogus': expected one of"),
        ("drlr:nokey=1", "unknown config key 'algo.nokey'"),
    ],
)
def test_bench_rejects_a_bad_algo_variant_in_one_line(program, message, capsys):
    assert main(["bench", f"algos={program}"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
