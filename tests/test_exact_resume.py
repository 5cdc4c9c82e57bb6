"""Exact resume: a run SIGKILLed and resumed ends bitwise-identical to an uninterrupted one.

Deterministic mode is the single-process collector with ``threads=1``; the project tasks save
their state (``get_exact_state``), the checkpoint the collector's half-finished episode
(:mod:`drlr.run.exact_resume`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import torch
from conftest import wait_while_running
from tensordict import TensorDict

from drlr.cli import main
from drlr.files.safe_io import is_safe_pt, load_pt
from drlr.run.checkpoint import load_state, write_manifest
from drlr.sweep.record import checkpoint_frames

TOTAL = 600
RUN = [
    "env=bucket_loading",  # 150-step episodes: every kill below falls inside one
    "algo=drlr",
    "collector=single",
    "threads=1",
    "seed=3",
    f"total_frames={TOTAL}",
    "init_random_frames=150",
    "eval.interval=300",
    "eval.episodes=1",
    "checkpoint.interval=100",
    "log_interval=100",
    "logger=csv",
    "progress=false",
    "algo.batch_size=16",
    "algo.actor_net.hidden=[16]",
    "algo.critic_net.hidden=[16]",
    "ref.steps=50",
    "ref.net.hidden=[16]",
    "reference.eval_episodes=0",
]


def _start(args: list[str]) -> subprocess.Popen:
    """``drlr train`` in a fresh interpreter; stderr to a file (see tests/test_stop_resume.py)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    err = tempfile.NamedTemporaryFile("w+", suffix=".stderr", delete=False)
    proc = subprocess.Popen(
        [sys.executable, "-m", "drlr.cli", "train", *args],
        stdout=subprocess.DEVNULL,
        stderr=err,
        env=env,
    )
    proc.stderr_path = Path(err.name)
    return proc


def _stderr(proc: subprocess.Popen) -> str:
    return proc.stderr_path.read_text()


def _kill_after_a_new_checkpoint(args: list[str], run_dir: Path, timeout: float = 180) -> str:
    """Start the run, SIGKILL it as soon as a checkpoint newer than the current one appears."""
    before = checkpoint_frames(run_dir) or 0
    proc = _start(args)
    wait_while_running(proc, lambda: (checkpoint_frames(run_dir) or 0) > before, timeout, 0.02)
    proc.kill()
    proc.wait()
    assert (checkpoint_frames(run_dir) or 0) < TOTAL, "killed too late: the run was complete"
    return _stderr(proc)


def _scalars(run_dir: Path) -> dict[str, str]:
    root = run_dir / "metrics" / "scalars"
    return {str(p.relative_to(root)): p.read_text() for p in sorted(root.rglob("*.csv"))}


def _steps(text: str) -> list[int]:
    return [int(float(line.split(",")[0])) for line in text.splitlines() if line]


def _leaves(value, prefix: str = "") -> dict[str, object]:
    """Every leaf (tensor, counter, RNG state entry) of a nested checkpoint state, by path."""
    if isinstance(value, dict | list | tuple):
        items = value.items() if isinstance(value, dict) else enumerate(value)
        out: dict[str, object] = {}
        for key, item in items:
            out.update(_leaves(item, f"{prefix}/{key}"))
        return out
    return {prefix: value}


def _same(a: object, b: object) -> bool:
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    return a == b


def _replay(ckpt: Path) -> dict[str, object]:
    """The replay's files: data files by SHA-256, TensorDict's ``meta.json`` by content (a
    restored buffer may list its keys in another order)."""
    files = json.loads((ckpt / "manifest.json").read_text())["files"]
    return {
        k: json.loads((ckpt / k).read_text()) if k.endswith("meta.json") else v["sha256"]
        for k, v in files.items()
        if k.startswith("replay/")
    }


@pytest.mark.parametrize(
    "options",
    [[], ["algo.pi_episodes=0.5"]],  # pi_episodes: the episode's flag is in the carried tensordict
    ids=["drlr", "pi_episodes"],
)
def test_a_run_killed_three_times_ends_bitwise_identical(tmp_path, options):
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    proc = _start([*RUN, *options, f"run_dir={straight}"])
    assert proc.wait(timeout=300) == 0, _stderr(proc)

    errs = [_kill_after_a_new_checkpoint([*RUN, *options, f"run_dir={killed}"], killed)]
    kills = [checkpoint_frames(killed)]
    for _ in range(2):
        errs.append(_kill_after_a_new_checkpoint([f"resume={killed}"], killed))
        kills.append(checkpoint_frames(killed))
    proc = _start([f"resume={killed}"])
    assert proc.wait(timeout=300) == 0, _stderr(proc)
    errs.append(_stderr(proc))
    assert kills == sorted(set(kills)) and 0 < kills[0] and kills[-1] < TOTAL, kills
    assert not any("not exactly" in e for e in errs), errs

    a = straight / "checkpoints" / f"ckpt-{TOTAL:010d}"
    b = killed / "checkpoints" / f"ckpt-{TOTAL:010d}"
    sa, sb = _leaves(load_state(a)), _leaves(load_state(b))
    assert sa.keys() == sb.keys()
    assert sum(isinstance(v, torch.Tensor) for v in sa.values()) > 50
    differ = [k for k in sa if not k.startswith("/config/") and not _same(sa[k], sb[k])]
    assert not differ, f"killed at {kills}: these entries differ: {differ[:10]}"
    assert _replay(a) == _replay(b) != {}

    ours, theirs = _scalars(straight), _scalars(killed)
    assert ours.keys() == theirs.keys()
    for name, text in theirs.items():
        steps = _steps(text)
        assert steps == sorted(set(steps)), f"{name}: duplicate or unordered steps {steps}"
        if name != "train/fps.csv":  # wall-clock speed: the only scalar allowed to differ
            assert text == ours[name], f"{name} differs after kills at {kills}"
    assert _steps(theirs["eval/rl/return.csv"]) == [300, 600]


@pytest.mark.parametrize(
    "factory, kwargs",
    [
        ("drlr.envs.bucket_loading:make_bucket_loading_env", {"num_envs": 2}),
        ("drlr.envs.open_drawer:make_open_drawer_env", {"num_envs": 2}),
        ("drlr.envs.open_drawer:make_open_drawer_env", {"num_envs": 1}),
    ],
)
def test_a_task_continues_bitwise_from_its_saved_state(tmp_path, factory, kwargs):
    """Save a task's state mid-episode (safe file), load it into an env seeded otherwise: the same
    actions give bitwise the same outputs, across resets (drawer: 500 steps, bucket: 150)."""
    from drlr.envs.factory import resolve

    make = resolve(factory)
    live, fresh = make(seed=1, **kwargs), make(seed=7, **kwargs)
    gen = torch.Generator().manual_seed(0)
    shape = live.action_spec.shape
    actions = [torch.rand(shape, generator=gen) * 2 - 1 for _ in range(560)]

    def run(env, steps):
        outs = []
        for action in steps:
            td = env.step(TensorDict({"action": action}, env.batch_size))["next"]
            outs.append(td.select("observation", "reward", "done", "success").clone())
            if td["done"].any():
                env.reset(TensorDict({"_reset": td["done"].clone()}, env.batch_size))
        return torch.stack(outs)

    live.reset()
    fresh.reset()
    run(live, actions[:400])
    path = tmp_path / "env_state.pt"
    torch.save(live.get_exact_state(), path)
    assert is_safe_pt(path)
    fresh.set_exact_state(load_pt(path, "env state"))
    expected, got = run(live, actions[400:]), run(fresh, actions[400:])
    assert expected["done"].any()  # a reset happened after the save
    assert (expected == got).all()


def test_an_older_checkpoint_resumes_and_says_it_is_not_exact(tmp_path, capsys):
    run_dir = tmp_path / "run"
    tiny = [a for a in RUN if not a.startswith(("algo=", "total_frames=", "eval.interval="))]
    args = [*tiny, "algo=sac", "total_frames=200", "eval.interval=1000", f"run_dir={run_dir}"]
    assert main(["train", *args]) == 0
    ckpt = run_dir / "checkpoints" / "ckpt-0000000200"
    state = load_state(ckpt)
    assert state["exact_collector"]["frames"] == 200
    del state["exact_collector"]  # as drlr wrote checkpoints before exact resume
    torch.save(state, ckpt / "state.pt")
    write_manifest(ckpt)
    capsys.readouterr()
    assert main(["train", f"resume={run_dir}", "total_frames=300"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "not exactly" in err[0] and "older drlr" in err[0], err
    assert checkpoint_frames(run_dir) == 300
