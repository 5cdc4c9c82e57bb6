"""Atomic checkpoints: latest pointer, incomplete folders ignored, pruning, clear errors."""

import pytest
import torch

from drlr import DrlrError
from drlr.checkpoint import latest_checkpoint, load_state, rng_state, save_checkpoint, set_rng_state


def test_latest_points_to_newest_and_old_ones_are_pruned(tmp_path):
    for frames in (100, 200, 300):
        save_checkpoint(tmp_path, frames, {"frames": frames}, keep=2)
    assert latest_checkpoint(tmp_path).name == "ckpt-0000000300"
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("ckpt-*")) == [
        "ckpt-0000000200",
        "ckpt-0000000300",
    ]
    assert load_state(latest_checkpoint(tmp_path))["frames"] == 300


def test_an_interrupted_write_leaves_the_last_complete_checkpoint(tmp_path):
    save_checkpoint(tmp_path, 100, {"frames": 100})
    half = tmp_path / "checkpoints" / "ckpt-0000000200.tmp"  # what a kill during the write leaves
    half.mkdir()
    (half / "state.pt").write_bytes(b"partial")
    assert load_state(latest_checkpoint(tmp_path))["frames"] == 100
    save_checkpoint(tmp_path, 200, {"frames": 200})  # the next save replaces the leftover
    assert load_state(latest_checkpoint(tmp_path))["frames"] == 200


def test_missing_or_damaged_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(DrlrError, match="no checkpoint found"):
        latest_checkpoint(tmp_path)
    ckpt = save_checkpoint(tmp_path, 1, {"frames": 1})
    (ckpt / "state.pt").write_bytes(b"garbage")
    with pytest.raises(DrlrError, match="cannot read the checkpoint"):
        load_state(ckpt)


def test_rng_state_round_trip():
    state = rng_state()
    a = torch.rand(3)
    set_rng_state(state)
    assert torch.equal(torch.rand(3), a)
