"""Atomic checkpoints: latest pointer, incomplete folders ignored, pruning, clear errors, safe form."""

import random

import numpy as np
import pytest
import torch

from drlr import DrlrError
from drlr.cli import main
from drlr.run.checkpoint import (
    convert_run,
    latest_checkpoint,
    load_state,
    rng_state,
    save_checkpoint,
    set_rng_state,
)


def _state(frames, **extra):
    return {"frames": frames, "config": {"seed": 0}, **extra}


def test_latest_points_to_newest_and_old_ones_are_pruned(tmp_path):
    for frames in (100, 200, 300):
        save_checkpoint(tmp_path, frames, _state(frames), keep=2)
    assert latest_checkpoint(tmp_path).name == "ckpt-0000000300"
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("ckpt-*")) == [
        "ckpt-0000000200",
        "ckpt-0000000300",
    ]
    assert load_state(latest_checkpoint(tmp_path))["frames"] == 300


def test_an_interrupted_write_leaves_the_last_complete_checkpoint(tmp_path):
    save_checkpoint(tmp_path, 100, _state(100))
    half = tmp_path / "checkpoints" / "ckpt-0000000200.tmp"  # what a kill during the write leaves
    half.mkdir()
    (half / "state.pt").write_bytes(b"partial")
    assert load_state(latest_checkpoint(tmp_path))["frames"] == 100
    save_checkpoint(tmp_path, 200, _state(200))  # the next save replaces the leftover
    assert load_state(latest_checkpoint(tmp_path))["frames"] == 200


def test_missing_or_damaged_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(DrlrError, match="no checkpoint found"):
        latest_checkpoint(tmp_path)
    ckpt = save_checkpoint(tmp_path, 1, _state(1))
    (ckpt / "state.pt").write_bytes(b"garbage")
    with pytest.raises(DrlrError, match="cannot read the checkpoint"):
        load_state(ckpt)


def test_a_run_without_checkpoints_says_it_was_trained_with_interval_0(tmp_path):
    (tmp_path / "config.yaml").write_text("checkpoint:\n  interval: 0\n  keep: 2\n")
    with pytest.raises(DrlrError, match=r"trained with checkpoint.interval=0, which writes none"):
        latest_checkpoint(tmp_path)
    (tmp_path / "config.yaml").write_text("checkpoint:\n  interval: 100\n")  # written elsewhere
    with pytest.raises(DrlrError, match=r"pass a run dir written by `drlr train`$"):
        latest_checkpoint(tmp_path)


def test_rng_state_round_trip_through_a_safe_file(tmp_path):
    np.random.seed(5)
    np.random.standard_normal()  # leaves a cached Gaussian in NumPy's state
    ckpt = save_checkpoint(tmp_path, 1, _state(1, rng=rng_state()))
    assert torch.serialization.get_unsafe_globals_in_checkpoint(ckpt / "state.pt") == []
    a = (torch.rand(3), np.random.standard_normal(4), random.random())
    set_rng_state(load_state(ckpt)["rng"])
    b = (torch.rand(3), np.random.standard_normal(4), random.random())
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_checkpoints_with_numpy_rng_state_still_load(tmp_path):
    """Checkpoints written before the change hold np.random.get_state() (an ndarray)."""
    old = {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
    }
    ckpt = save_checkpoint(tmp_path, 1, _state(1, rng=old))
    a = np.random.standard_normal(4)
    set_rng_state(load_state(ckpt)["rng"])
    assert np.array_equal(np.random.standard_normal(4), a)


def test_latest_must_name_a_checkpoint_folder(tmp_path, capsys):
    save_checkpoint(tmp_path / "other", 1, _state(1))
    save_checkpoint(tmp_path / "run", 1, _state(1))
    (tmp_path / "run" / "checkpoints" / "latest").write_text(
        "../../other/checkpoints/ckpt-0000000001"
    )
    # never follows the pointer out of the run: the run's own newest checkpoint, and one line why
    assert (
        latest_checkpoint(tmp_path / "run") == tmp_path / "run" / "checkpoints" / "ckpt-0000000001"
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a checkpoint folder" in err[0]


def _replay_like(folder):
    (folder / "extra").mkdir()
    (folder / "extra" / "rows.bin").write_bytes(bytes(range(200)))


@pytest.mark.parametrize(
    "damage", ["truncate a file", "delete a file", "dangling latest", "no state.pt"]
)
def test_resume_falls_back_to_the_newest_complete_checkpoint(tmp_path, capsys, damage):
    for frames in (100, 200):
        save_checkpoint(tmp_path, frames, _state(frames), _replay_like, keep=2)
    newest = tmp_path / "checkpoints" / "ckpt-0000000200"
    manifest = (newest / "manifest.json").read_text()
    assert "extra/rows.bin" in manifest and "state.pt" in manifest
    if damage == "truncate a file":
        (newest / "extra" / "rows.bin").write_bytes(bytes(range(100)))
    elif damage == "delete a file":
        (newest / "extra" / "rows.bin").unlink()
    elif damage == "dangling latest":
        (tmp_path / "checkpoints" / "latest").write_text("ckpt-0000000300")
    else:
        (newest / "state.pt").unlink()
    expected = 200 if damage == "dangling latest" else 100  # the newest folder that verifies
    assert load_state(latest_checkpoint(tmp_path))["frames"] == expected
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "using the newest complete checkpoint" in err[0]
    assert err[0].endswith(f"ckpt-{expected:010d}")


def test_no_complete_checkpoint_left_is_one_clear_error(tmp_path):
    ckpt = save_checkpoint(tmp_path, 100, _state(100), _replay_like)
    (ckpt / "extra" / "rows.bin").write_bytes(b"x")
    with pytest.raises(
        DrlrError, match="rows.bin differs from the manifest.*no older complete checkpoint"
    ):
        latest_checkpoint(tmp_path)
    with pytest.raises(DrlrError, match="damaged"):  # the checkpoint folder itself, named directly
        latest_checkpoint(ckpt)


def test_convert_rewrites_a_trusted_run_so_it_opens_safely(tmp_path, capsys):
    ckpt = save_checkpoint(tmp_path, 7, _state(7, lr=np.float64(0.5), w=np.arange(3.0)))
    with pytest.raises(DrlrError, match=r"state.pt: refused .*scalar.*drlr convert checkpoint="):
        load_state(ckpt)
    assert main(["convert", f"checkpoint={tmp_path}"]) == 0  # the `drlr convert` command
    assert f"converted {ckpt / 'state.pt'}" in capsys.readouterr().out
    state = load_state(ckpt)
    assert state["lr"] == 0.5 and torch.equal(state["w"], torch.arange(3.0, dtype=torch.float64))
    assert convert_run(tmp_path) == []  # already safe: nothing rewritten
