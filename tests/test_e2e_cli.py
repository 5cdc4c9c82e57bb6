"""End to end through the `drlr` command: multi-process SAC, checkpoint, resume, eval, bad input, SIGKILL."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import torch
import yaml
from conftest import FAST, run_cli

TRAIN = [
    *FAST,
    "env=pendulum",
    "algo=sac",
    "collector=multisync",
    "collector.num_workers=2",
    "collector.frames_per_batch=100",
    "init_random_frames=200",
    "algo.utd=0.5",
    "eval.episodes=1",
    "eval.interval=400",
    "checkpoint.interval=300",
    "logger.wandb.mode=offline",
    "log_interval=50",
]


def _csv(path):
    return [tuple(map(float, line.split(","))) for line in path.read_text().splitlines() if line]


def _snapshot(root):
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*") if p.is_file()}


def test_train_resume_eval_and_bad_input(tmp_path):
    run = tmp_path / "run"
    res = run_cli("train", *TRAIN, "total_frames=600", f"run_dir={run}", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert f"run directory {run}" in res.stdout and "checkpoint" in res.stdout
    assert (run / "checkpoints" / "latest").read_text() == "ckpt-0000000600"
    assert _csv(run / "metrics" / "scalars" / "eval" / "rl" / "return.csv")[-1][0] == 600
    assert "rl: " in res.stdout and "<- the RL policy alone" in res.stdout
    offline = sorted((run / "wandb").glob("offline-run-*"))
    assert len(offline) == 1 and any(offline[0].glob("*.wandb"))

    res = run_cli("train", f"resume={run}", "total_frames=900", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (run / "checkpoints" / "latest").read_text() == "ckpt-0000000900"
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert (saved["total_frames"], saved["resume"]) == (900, None)  # the budget it trained to
    sizes = _csv(run / "metrics" / "scalars" / "replay" / "size.csv")
    assert sizes[-1] == (900.0, 900.0)  # the restored 600 transitions plus 300 new ones
    runs = sorted((run / "wandb").glob("offline-run-*"))
    assert (
        len(runs) == 2 and runs[0].name.split("-")[-1] == runs[1].name.split("-")[-1]
    )  # same W&B run id

    res = run_cli("eval", f"checkpoint={run}", "episodes=2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (
        "checkpoint at 900 frames" in res.stdout
        and "rl: " in res.stdout
        and "return=" in res.stdout
        and "episode_length=200" in res.stdout
    )

    before = _snapshot(run)
    np.savez(
        tmp_path / "bad.npz",
        observations=np.full((10, 3), np.nan, np.float32),
        actions=np.zeros((10, 1), np.float32),
        rewards=np.zeros(10),
        terminations=np.zeros(10, bool),
        truncations=np.zeros(10, bool),
    )
    for args in (
        [f"run_dir={run}", "algo.demo_batch_size=8", f"demos.path={tmp_path / 'bad.npz'}"],
        [f"run_dir={run}", "algo.learning_rate=1"],
        [f"resume={run}", "total_frames=500"],
    ):
        res = run_cli("train", *args, cwd=tmp_path)
        assert res.returncode == 2, (args, res.stderr[-2000:])
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("drlr train: error:"), res.stderr
    assert _snapshot(run) == before


def test_sigkilled_run_resumes_from_its_last_checkpoint(tmp_path):
    run = tmp_path / "run"
    args = [
        *FAST,
        "env=pendulum",
        "algo=sac",
        "init_random_frames=100",
        "collector.frames_per_batch=50",
        "algo.utd=0.2",
        "eval.interval=0",
        "checkpoint.interval=100",
        "logger=csv",
        "log_interval=10",
        "total_frames=100000",
        f"run_dir={run}",
    ]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "drlr.cli", "train", *args],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    latest = run / "checkpoints" / "latest"
    deadline = time.time() + 120
    while time.time() < deadline and not (
        latest.exists() and latest.read_text() >= "ckpt-0000000300"
    ):
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    saved = int(latest.read_text().split("-")[1])
    assert saved >= 300
    state = torch.load(run / "checkpoints" / latest.read_text() / "state.pt", weights_only=False)
    assert state["frames"] == saved
    res = run_cli("train", f"resume={run}", f"total_frames={saved + 100}", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    sizes = _csv(run / "metrics" / "scalars" / "replay" / "size.csv")
    assert sizes[-1] == (saved + 100.0, saved + 100.0)
