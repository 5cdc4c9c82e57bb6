"""A write that fails for want of space (ENOSPC, a quota, a file-size limit) at each write site
ends in one line and exit 2, and loses nothing: the last complete checkpoint stays what
``latest`` names, no partial checkpoint or dataset is left, and the run resumes afterwards.

The checkpoint and demo sites run the real command on the real filesystem under a file-size
limit (``RLIMIT_FSIZE``: a write past it fails with EFBIG, as it fails with ENOSPC on a full
disk); the metrics site injects ENOSPC into the CSV writer of an in-process run.
"""

from __future__ import annotations

import errno
import os
import resource
import signal
import subprocess
from pathlib import Path

import pytest
from conftest import PENDULUM_SAC, run_cli
from torchrl.record.loggers.csv import CSVExperiment

from drlr import DrlrError
from drlr.config import compose
from drlr.run.checkpoint import latest_checkpoint
from drlr.run.training import TrainingRun

TRAIN = PENDULUM_SAC
LIMIT = 20_000  # bytes a file may grow to: more than any metrics CSV here, less than state.pt


def drlr(*args: str, cwd: Path, limit: int | None = None) -> subprocess.CompletedProcess:
    """``drlr <args>``, optionally under a file-size limit (SIGXFSZ ignored, so writes past it
    fail with EFBIG instead of killing the process)."""

    def limited() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return run_cli(*args, cwd=cwd, preexec_fn=limited if limit else None)


def one_line(proc: subprocess.CompletedProcess) -> str:
    """The command's one error line (a notice such as "resuming ... not exactly" may precede it)."""
    assert proc.returncode == 2, proc.stderr[-3000:]
    errors = [line for line in proc.stderr.splitlines() if ": error: " in line]
    assert len(errors) == 1 and proc.stderr.strip().endswith(errors[0]), proc.stderr[-3000:]
    return errors[0]


def test_a_checkpoint_that_cannot_be_written_keeps_the_last_one_and_resumes(tmp_path):
    run = tmp_path / "run"
    assert drlr("train", *TRAIN, "total_frames=200", f"run_dir={run}", cwd=tmp_path).returncode == 0
    line = one_line(drlr("train", f"resume={run}", "total_frames=400", cwd=tmp_path, limit=LIMIT))
    assert line.startswith("drlr train: error: checkpoint ckpt-0000000400 not written (")
    assert (
        f"the last complete checkpoint, {run / 'checkpoints' / 'ckpt-0000000200'}, is intact"
        in line
    )
    assert f"continue with drlr train resume={run}" in line
    assert latest_checkpoint(run).name == "ckpt-0000000200"
    assert not list((run / "checkpoints").glob("*.tmp"))
    done = drlr("train", f"resume={run}", "total_frames=400", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert latest_checkpoint(run).name == "ckpt-0000000400"


def test_a_first_checkpoint_that_cannot_be_written_leaves_no_partial_one(tmp_path):
    run = tmp_path / "run"
    args = ("train", *TRAIN, "total_frames=200", f"run_dir={run}")
    line = one_line(drlr(*args, cwd=tmp_path, limit=LIMIT))
    assert "checkpoint ckpt-0000000200 not written" in line
    assert "no checkpoint was complete yet" in line
    assert list((run / "checkpoints").iterdir()) == []


def test_a_metrics_write_that_fails_keeps_the_last_checkpoint_and_resumes(tmp_path, monkeypatch):
    run = tmp_path / "run"
    cfg = compose([*TRAIN, "total_frames=400", "log_interval=20", f"run_dir={run}"])
    real = CSVExperiment.add_scalar

    def full_after_the_first_checkpoint(self, name, value, global_step=None):
        if (run / "checkpoints" / "latest").exists():
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), f"{self.log_dir}/{name}.csv")
        return real(self, name, value, global_step)

    monkeypatch.setattr(CSVExperiment, "add_scalar", full_after_the_first_checkpoint)
    with pytest.raises(DrlrError) as info:
        TrainingRun(cfg).train()
    line = str(info.value)
    assert "\n" not in line and "No space left on device" in line
    assert "the last complete checkpoint" in line and f"resume={run}" in line
    monkeypatch.setattr(CSVExperiment, "add_scalar", real)
    resumed = TrainingRun(compose([f"resume={run}"]), resume=str(run)).train()
    assert resumed["frames"] == 400
    assert latest_checkpoint(run).name == "ckpt-0000000400"


def test_a_demo_recording_that_cannot_be_written_leaves_no_dataset(tmp_path):
    out = tmp_path / "demos"
    args = ("demos", "record", "env=mountain_car", "n=2", f"out={out}", "seed=1")
    line = one_line(drlr(*args, cwd=tmp_path, limit=LIMIT))
    assert "the dataset of 2 episodes needs about" in line and "file-size limit" in line
    assert "nothing was written" in line
    assert not out.exists()
    assert drlr(*args, cwd=tmp_path).returncode == 0  # with space, the same command records
    assert out.exists()
