"""Shared fixtures: small configs, tiny demo datasets, one torch thread and a CLI runner."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("WANDB_SILENT", "true")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

FAST = [
    "algo.batch_size=32",
    "algo.actor_net.hidden=[32,32]",
    "algo.critic_net.hidden=[32,32]",
    "progress=false",
]


# `drlr train` of plain SAC on Pendulum with small nets, checkpoints every 200 frames, one seed
PENDULUM_SAC = [
    "env=pendulum",
    "algo=sac",
    *FAST,
    "logger=csv",
    "eval.interval=0",
    "checkpoint.interval=200",
    "threads=1",
    "seed=3",
]


def cli_env() -> dict[str, str]:
    """The environment of a ``drlr`` subprocess: W&B offline, no warnings."""
    return {**os.environ, "WANDB_MODE": "offline", "PYTHONWARNINGS": "ignore"}


def run_cli(*args: str, cwd: Path, timeout: float = 300, **popen) -> subprocess.CompletedProcess:
    """Run ``drlr <args>`` in a fresh interpreter (as a user would); ``popen``: more arguments of
    ``subprocess.run`` (``preexec_fn``)."""
    return subprocess.run(
        [sys.executable, "-m", "drlr.cli", *args],
        cwd=cwd,
        env=cli_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
        **popen,
    )


@pytest.fixture
def one_thread():
    """One torch thread for the test, restored after: with tiny networks intra-op threads only
    contend on a shared CPU (30x slower measured here). A module opts in with
    ``pytestmark = pytest.mark.usefixtures("one_thread")``."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def pendulum_episodes():
    """Three short Pendulum-v1 episodes (TED trajectories) from a seeded random policy."""
    from drlr.envs import make_env

    env = make_env({"name": "Pendulum-v1", "max_episode_steps": 20}, seed=3)
    torch.manual_seed(0)
    rollout = env.rollout(60, break_when_any_done=False)
    env.close()
    return [rollout[i * 20 : (i + 1) * 20] for i in range(3)]


def wait_while_running(
    proc: subprocess.Popen, condition: Callable[[], bool], timeout: float = 180, poll: float = 0.05
) -> None:
    """Poll ``condition`` while the ``drlr`` subprocess runs; fail the test if it ends first
    (with its stderr, ``proc.stderr_path``) or the condition is not met within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            stderr = proc.stderr_path.read_text()[-2000:]
            pytest.fail(f"the run ended early ({proc.returncode}): {stderr}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("the run did not get there in time")
        time.sleep(poll)
