"""`drlr train -m`: the grid, the sweep record, and resuming a killed sweep without redoing cells."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from drlr import DrlrError
from drlr.cli import main
from drlr.sweep.grid import parse_grid
from drlr.sweep.record import CellLock, cell_state, checkpoint_frames

TINY = [
    "env=pendulum",
    "algo=sac",
    "total_frames=400",
    "checkpoint.interval=100",
    "eval.interval=0",
    "log_interval=100",
    "logger=csv",
    "algo.batch_size=32",
    "algo.actor_net.hidden=[32]",
    "algo.critic_net.hidden=[32]",
]


def test_grid_is_the_cartesian_product_in_command_order():
    grid = parse_grid(["env=open_drawer,bucket_loading", "total_frames=10", "seed=range(10,12)"])
    assert grid.common == ["total_frames=10"]
    assert grid.swept == ["env", "seed"]
    assert [c.name for c in grid.cells] == [
        "open_drawer-10",
        "open_drawer-11",
        "bucket_loading-10",
        "bucket_loading-11",
    ]
    assert grid.cells[2].overrides == ["env=bucket_loading", "seed=10"]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["seed=1"], "at least one sweep override"),
        (["seed=1,2", "run_dir=x"], "sweep.dir"),
        (["seed=1,2", "sweep.jobz=2"], "unknown sweep option"),
        (["seed=1,2", "algo=sac,sac"], "same run dir name"),
    ],
)
def test_bad_grids_are_one_line(args, needle):
    with pytest.raises(DrlrError, match=needle):
        parse_grid(args)


def test_unknown_key_fails_before_anything_is_written(tmp_path, capsys):
    sweep_dir = tmp_path / "sweep"
    code = main(["train", "-m", "seed=1,2", "algo.no_such_key=1", f"sweep.dir={sweep_dir}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no_such_key" in err[0]
    assert not sweep_dir.exists()


def test_a_cell_locked_by_another_process_is_left_alone(tmp_path, capsys):
    sweep_dir = tmp_path / "sweep"
    sweep_dir.mkdir()
    locks = [CellLock(sweep_dir, name) for name in ("1", "2")]
    assert all(lock.acquire() for lock in locks)
    try:
        code = main(["train", "-m", "seed=1,2", *TINY, f"sweep.dir={sweep_dir}"])
    finally:
        for lock in locks:
            lock.release()
    out = capsys.readouterr().out
    assert code == 1 and out.count("running in another process") == 3  # each cell, the summary
    assert "0 of 2 cells complete" in out and "2 still running in another process" in out
    assert "re-run the same command to retry" not in out  # nothing of this sweep failed
    assert not (sweep_dir / "1").exists() and not (sweep_dir / "2").exists()


def test_a_part_whose_common_overrides_differ_names_them_and_how_to_run_parts(tmp_path, capsys):
    """seed=10 and ref=td3bc single-valued: common overrides, not axes; a second part with seed=11
    is refused in one line that says what differs and how a grid is run in parts."""
    sweep_dir = tmp_path / "sweep"
    first = ["train", "-m", "seed=10", "algo=sac,td3", "total_frames=300", f"sweep.dir={sweep_dir}"]
    assert main([*first, "sweep.plan_only=true"]) == 0
    capsys.readouterr()
    second = [o.replace("seed=10", "seed=11") for o in first]
    assert main([*second, "sweep.plan_only=true"]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "(seed=10 there, seed=11 here)" in err and "sweep.plan_only=true" in err
    record = yaml.safe_load((sweep_dir / "sweep.yaml").read_text())
    assert [c["name"] for c in record["cells"]] == ["sac", "td3"]  # nothing added


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            h.update(str(path.relative_to(folder)).encode() + path.read_bytes())
    return h.hexdigest()


def test_killed_sweep_resumes_without_redoing_the_finished_cell(tmp_path):
    sweep_dir = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "drlr.cli", "train", "-m", "seed=1,2", *TINY]
    cmd += [f"sweep.dir={sweep_dir}", "sweep.jobs=1"]
    first, second = sweep_dir / "1", sweep_dir / "2"
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True
    )
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline:  # kill once cell 1 is done and cell 2 is part-way
            frames = checkpoint_frames(second) if second.exists() else None
            if frames is not None and cell_state(first) == "complete":
                break
            assert proc.poll() is None, proc.stdout.read().decode()
            time.sleep(0.1)
        else:
            pytest.fail("the sweep did not reach the second cell in time")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert cell_state(second) == "resume", "cell 2 finished before the kill; make it longer"
    finished = _digest(first)

    out = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "2 cells" in out.stdout and "1 complete, 1 to resume, 0 to start" in out.stdout
    assert _digest(first) == finished  # the finished cell was not touched
    assert cell_state(second) == "complete" and checkpoint_frames(second) == 400
    log = (sweep_dir / "logs" / "2.log").read_text()
    assert log.count(" fresh on core ") == 1 and log.count(" resume on core ") == 1
    record = yaml.safe_load((sweep_dir / "sweep.yaml").read_text())
    assert [c["name"] for c in record["cells"]] == ["1", "2"] and len(record["commands"]) == 2
    steps = [
        int(float(line.split(",")[0]))
        for line in (second / "metrics" / "scalars" / "train" / "fps.csv").read_text().splitlines()
        if line
    ]
    assert steps[-1] >= 300


def test_a_single_value_of_a_recorded_axis_adds_cells_to_the_sweep(tmp_path):
    sweep_dir = tmp_path / "sweep"
    assert (
        main(
            [
                "train",
                "-m",
                "algo=sac,td3",
                "seed=1,2",
                "total_frames=300",
                f"sweep.dir={sweep_dir}",
                "sweep.plan_only=true",
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "train",
                "-m",
                "algo=drlr",
                "seed=1,2",
                "total_frames=300",
                f"sweep.dir={sweep_dir}",
                "sweep.plan_only=true",
            ]
        )
        == 0
    )
    record = yaml.safe_load((sweep_dir / "sweep.yaml").read_text())
    assert record["common"] == ["total_frames=300"]
    assert [c["name"] for c in record["cells"]] == [
        "sac-1",
        "sac-2",
        "td3-1",
        "td3-2",
        "drlr-1",
        "drlr-2",
    ]
    grid = parse_grid(["algo=drlr", "seed=3"], axis_keys=["algo", "seed"])
    assert grid.common == [] and [c.name for c in grid.cells] == ["drlr-3"]


def test_the_summary_counts_a_cell_another_process_completed_meanwhile(tmp_path):
    """Cell 1 was skipped (locked) and its holder has finished it by the end; cell 2 was skipped
    and is still short; cell 3 failed here. The last line says each, from the state on disk."""
    from drlr.sweep.command import _summary
    from drlr.sweep.local import CellResult

    sweep_dir = tmp_path / "sweep"
    grid = parse_grid(["seed=1,2,3", "total_frames=300"])
    for name, frames in (("1", 300), ("2", 100)):
        ckpt = sweep_dir / name / "checkpoints" / f"ckpt-{frames}"
        ckpt.mkdir(parents=True)
        (ckpt / "state.pt").write_bytes(b"")
        (sweep_dir / name / "checkpoints" / "latest").write_text(ckpt.name)
        (sweep_dir / name / "config.yaml").write_text("total_frames: 300\n")
    cells = {c.name: c for c in grid.cells}
    results = [
        CellResult(cells["1"], "skipped"),
        CellResult(cells["2"], "skipped"),
        CellResult(cells["3"], "failed"),
    ]
    assert _summary(sweep_dir, grid, results) == (
        f"drlr sweep: 1 of 3 cells complete in {sweep_dir}; 1 still running in another process "
        "(it reports them); 1 not: re-run the same command to retry"
    )
