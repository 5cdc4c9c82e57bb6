"""One writer per run (drlr.run.run_lock): a second ``drlr train`` on a live run ends at once in
one line naming the holder, the first finishes as it would have alone, and a SIGKILLed run
resumes at once (the kernel drops its lock)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from conftest import PENDULUM_SAC, cli_env

from drlr.files.file_lock import FileLock
from drlr.run.checkpoint import latest_checkpoint, load_state

TRAIN = ["train", *PENDULUM_SAC]


def start(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "drlr.cli", *args],
        cwd=cwd,
        env=cli_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: the whole run can be killed
    )


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 240) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.monotonic() < end, f"{path} did not appear"
        time.sleep(0.2)


def final_weights(run_dir: Path) -> dict[str, torch.Tensor]:
    return load_state(latest_checkpoint(run_dir))["loss"]


def test_a_second_writer_is_refused_and_the_first_finishes_as_alone(tmp_path):
    first = start(*TRAIN, "total_frames=3000", f"run_dir={tmp_path / 'R'}", cwd=tmp_path)
    alone = start(*TRAIN, "total_frames=3000", f"run_dir={tmp_path / 'alone'}", cwd=tmp_path)
    try:
        wait_for(tmp_path / "R" / "checkpoints" / "latest", first)
        seconds = [
            start(*TRAIN, "total_frames=8000", f"run_dir={tmp_path / 'R'}", cwd=tmp_path),
            start("train", f"resume={tmp_path / 'R'}", "total_frames=8000", cwd=tmp_path),
        ]
        for proc in seconds:
            _, err = proc.communicate(timeout=120)
            assert proc.returncode == 2, err[-2000:]
            line = err.strip()
            assert "\n" not in line, line
            assert f"is in use: drlr process {first.pid} on " in line
            assert f"drlr train resume={tmp_path / 'R'}" in line
        assert first.poll() is None, "the first run ended before the second writers were tried"
    finally:
        out = [p.communicate(timeout=300) for p in (first, alone)]
    assert first.returncode == 0 and alone.returncode == 0, [o[1][-2000:] for o in out]
    got, want = final_weights(tmp_path / "R"), final_weights(tmp_path / "alone")
    assert got.keys() == want.keys()
    for key in want:
        torch.testing.assert_close(got[key], want[key], rtol=0, atol=0, msg=key)


def test_a_sigkilled_run_resumes_at_once_with_no_stale_lock(tmp_path):
    run = tmp_path / "R"
    proc = start(*TRAIN, "total_frames=100000", f"run_dir={run}", cwd=tmp_path)
    wait_for(run / "checkpoints" / "latest", proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert (run / ".lock").exists()  # the file stays; its lock went with the process
    done = start("train", f"resume={run}", "total_frames=1000", cwd=tmp_path)
    _, err = done.communicate(timeout=300)
    assert done.returncode == 0, err[-2000:]
    assert latest_checkpoint(run).name == "ckpt-0000001000"


def test_the_lock_names_its_holder_and_is_refused_to_a_second_open(tmp_path):
    first, second = FileLock(tmp_path / "x.lock"), FileLock(tmp_path / "x.lock")
    assert first.acquire() and not second.acquire()
    assert first.holder()["pid"] == str(os.getpid())
    first.release()
    assert second.acquire()  # released: the next taker gets it
    second.release(undo=True)
    assert (tmp_path / "x.lock").read_text().startswith(f"pid={os.getpid()} ")


@pytest.mark.parametrize("resume", [False, True])
def test_a_python_run_holds_its_dir_until_train_returns(tmp_path, resume):
    from drlr.run.run_lock import lock_run_dir, release_run_dir

    lock = lock_run_dir(tmp_path / "run", resume)
    assert lock_run_dir(tmp_path / "run", resume) is lock  # the same process: handed back
    assert not FileLock(tmp_path / "run" / ".lock").acquire()  # any other open file: refused
    release_run_dir(lock)
    assert FileLock(tmp_path / "run" / ".lock").acquire()
