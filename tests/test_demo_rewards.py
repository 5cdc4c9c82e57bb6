"""Demos carry the rewards of the task they train: the sparse drawer ships its own, training
refuses demos of the task recorded with another reward kind, old runs still open."""

from __future__ import annotations

import pytest
import torch

from drlr import DrlrError
from drlr.cli import main
from drlr.config import compose
from drlr.config.compose import plain
from drlr.data import fingerprint, load_demos
from drlr.data.demo_task import check_demo_rewards, recorded_env
from drlr.run.assembly import demo_rewards_used, load_run_demos, resolve_demo_path, shipped_demos

DRAWER = ((23,), (9,))


@pytest.mark.parametrize(
    "env, folder, reward",
    [
        ("open_drawer_sparse", "open_drawer_sparse", "sparse"),
        ("open_drawer", "open_drawer", "dense"),
        ("bucket_loading", "bucket_loading", "sparse"),
    ],
)
def test_each_task_trains_on_demos_recorded_with_its_reward(env, folder, reward):
    cfg = compose([f"env={env}"])
    path = resolve_demo_path(cfg)
    assert path.name == folder
    assert recorded_env(path)["reward"] == reward == cfg.env.reward
    check_demo_rewards(path, plain(cfg.env))  # no error


def test_the_sparse_drawer_demos_are_the_dense_ones_with_the_sparse_reward(tmp_path):
    dense = load_demos(shipped_demos("open_drawer"), *DRAWER)
    sparse = load_demos(shipped_demos("open_drawer", "sparse"), *DRAWER)
    for key in ("observation", "action", ("next", "observation"), ("next", "terminated")):
        assert torch.equal(dense[key], sparse[key]), key
    gap = (dense["next", "reward"] - sparse["next", "reward"]).mean()
    assert 1.5 < float(gap) < 2.5  # the distance term (gain 2.0) the sparse reward drops
    # the first episode again, recorded now on the sparse drawer: the same rewards
    out = tmp_path / "one"
    args = ["demos", "record", "env=open_drawer_sparse", "quality=noisy", "noise=0.1", "n=1"]
    assert main([*args, "seed=0", f"out={out}"]) == 0
    again = load_demos(out, *DRAWER)
    n = again.shape[0]
    torch.testing.assert_close(again["next", "reward"], sparse["next", "reward"][:n])


def test_training_refuses_demos_recorded_with_another_reward(tmp_path, capsys):
    dense = str(shipped_demos("open_drawer"))
    args = ["train", "env=open_drawer_sparse", f"demos.path={dense}", f"run_dir={tmp_path / 'r'}"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "recorded with env.reward=dense" in err[0] and "env.reward=sparse" in err[0]
    assert not (tmp_path / "r" / "checkpoints").exists()


def test_a_reference_checkpoint_of_td3bc_refuses_them_too(tmp_path, capsys):
    dense = str(shipped_demos("open_drawer"))
    args = ["ref", "train", "env=open_drawer_sparse", f"demos={dense}", "ref=td3bc"]
    assert main([*args, f"out={tmp_path / 'ref.pt'}"]) == 2
    assert "recorded with env.reward=dense" in capsys.readouterr().err
    with pytest.raises(DrlrError, match="recorded with env.reward=dense"):
        check_demo_rewards(dense, {"name": "open_drawer", "reward": "sparse"})
    check_demo_rewards(dense, {"name": "bucket_loading", "reward": "sparse"})  # another task


def test_rewards_count_only_where_a_run_learns_from_them():
    assert demo_rewards_used(compose(["env=open_drawer_sparse", "algo=drlr"]))  # prefill: all
    off = ["env=open_drawer_sparse", "algo=drlr", "demos.prefill_replay=0"]
    assert not demo_rewards_used(compose(off))  # a BC reference and demo states only
    assert demo_rewards_used(compose([*off, "ref=td3bc"]))
    assert not demo_rewards_used(compose(["env=open_drawer_sparse", "algo=sac"]))
    assert demo_rewards_used(compose(["env=open_drawer_sparse", "algo=rlpd"]))  # rows train


def test_a_run_from_before_the_sparse_demos_opens_with_the_demos_it_trained_on():
    """Runs of the sparse drawer trained before it shipped demos of its own read the dense file:
    a trained agent is opened with the shipped dataset its reference was trained on."""
    cfg = compose(["env=open_drawer_sparse", "algo=drlr"])
    dense = load_demos(shipped_demos("open_drawer"), *DRAWER)
    opened = load_run_demos(cfg, 23, (9,), trained_on=fingerprint(dense))
    assert fingerprint(opened) == fingerprint(dense)
    assert fingerprint(load_run_demos(cfg, 23, (9,))) != fingerprint(dense)
