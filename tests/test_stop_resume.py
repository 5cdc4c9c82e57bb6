"""SIGTERM / SIGINT stop a run with a checkpoint; a run killed and resumed keeps the schedule of an
uninterrupted run and logs each step once."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from conftest import wait_while_running

from drlr.sweep.record import checkpoint_frames

TINY = [
    "env=pendulum",
    "algo=sac",
    "init_random_frames=100",
    "eval.interval=300",
    "eval.episodes=1",
    "checkpoint.interval=200",
    "log_interval=100",
    "logger=csv",
    "progress=false",
    "algo.batch_size=32",
    "algo.actor_net.hidden=[32]",
    "algo.critic_net.hidden=[32]",
]


def _start(args: list[str]) -> subprocess.Popen:
    """``drlr train`` in a subprocess; its stderr goes to a file (a pipe would stay open in
    processes the run leaves behind, such as multiprocessing's resource tracker)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "drlr.cli", "train", *args]
    err = tempfile.NamedTemporaryFile("w+", suffix=".stderr", delete=False)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, text=True, env=env)
    proc.stderr_path = Path(err.name)
    return proc


def _finish(proc: subprocess.Popen, timeout: float = 120) -> str:
    """Wait for the run to end; its stderr."""
    proc.wait(timeout=timeout)
    return proc.stderr_path.read_text()


def _steps(run_dir: Path, name: str) -> list[int]:
    path = run_dir / "metrics" / "scalars" / f"{name}.csv"
    return [int(float(line.split(",")[0])) for line in path.read_text().splitlines() if line]


@pytest.mark.parametrize("sig", [signal.SIGINT])
def test_signal_writes_a_checkpoint_and_says_how_to_resume(tmp_path, sig):
    run_dir = tmp_path / "run"
    proc = _start(
        [*TINY, "total_frames=100000", "checkpoint.interval=100000", f"run_dir={run_dir}"]
    )
    wait_while_running(
        proc, lambda: (run_dir / "metrics" / "scalars" / "train" / "fps.csv").exists()
    )
    proc.send_signal(sig)
    err = _finish(proc)
    lines = err.strip().splitlines()
    assert proc.returncode == 128 + sig, err
    assert len(lines) == 1 and f"stopped by {sig.name}" in lines[0], lines
    assert f"resume={run_dir}" in lines[0]
    frames = checkpoint_frames(run_dir)
    assert frames is not None and 0 < frames < 100000


def test_killed_and_stopped_run_resumes_on_the_same_schedule(tmp_path):
    run_dir = tmp_path / "run"
    total = 1500
    proc = _start([*TINY, f"total_frames={total}", f"run_dir={run_dir}"])
    wait_while_running(proc, lambda: (checkpoint_frames(run_dir) or 0) >= 400)
    proc.kill()  # SIGKILL: the rows logged after the checkpoint are collected again on resume
    proc.wait()
    killed_at = checkpoint_frames(run_dir)

    proc = _start([f"resume={run_dir}"])
    wait_while_running(proc, lambda: (checkpoint_frames(run_dir) or 0) >= killed_at + 200)
    proc.send_signal(signal.SIGTERM)
    err = _finish(proc)
    assert proc.returncode == 128 + signal.SIGTERM and "stopped by SIGTERM" in err, err
    stopped_at = checkpoint_frames(run_dir)
    assert stopped_at > killed_at

    done = subprocess.run(
        [sys.executable, "-m", "drlr.cli", "train", f"resume={run_dir}"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert checkpoint_frames(run_dir) == total
    # the evaluations fall where an uninterrupted run's do, each once
    assert _steps(run_dir, "eval/rl/return") == [300, 600, 900, 1200, 1500]
    for path in (run_dir / "metrics" / "scalars").rglob("*.csv"):
        steps = _steps(
            run_dir, str(path.relative_to(run_dir / "metrics" / "scalars").with_suffix(""))
        )
        assert steps == sorted(set(steps)), f"{path}: duplicate or unordered steps {steps}"


def _spawned_workers(pid: int) -> list[int]:
    """The collector worker processes (multiprocessing spawn children) of ``pid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (entry / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and b"spawn_main" in cmdline:
            out.append(int(entry.name))
    return out


def test_a_dead_collector_worker_stops_the_run_with_a_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    args = [
        *TINY,
        "collector=multisync",
        "collector.num_workers=2",
        "collector.frames_per_batch=20",
    ]
    proc = _start(
        [*args, "total_frames=100000", "checkpoint.interval=100000", f"run_dir={run_dir}"]
    )
    wait_while_running(
        proc, lambda: (run_dir / "metrics" / "scalars" / "train" / "fps.csv").exists()
    )
    workers = _spawned_workers(proc.pid)
    assert len(workers) == 2, workers
    os.kill(workers[1], signal.SIGKILL)
    err = _finish(proc)
    lines = err.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, err[-3000:]
    assert "collector worker" in lines[0] and "died" in lines[0] and f"resume={run_dir}" in lines[0]
    frames = checkpoint_frames(run_dir)
    assert frames is not None and frames > 0
