"""The scripted bucket-loading expert: quality on both evaluation settings, batching, pickling."""

from __future__ import annotations

import pickle

import pytest
import torch
from torchrl.envs.utils import step_mdp

from drlr import DrlrError
from drlr.envs.bucket_loading import make_bucket_loading_env
from drlr.envs.bucket_loading_expert import BucketLoadingExpert, evaluate_expert


@pytest.mark.parametrize("setting", ["sand", "stone"])
def test_expert_fills_and_reaches_the_end_pose(setting):
    out = evaluate_expert(setting, episodes=40, seed=11)
    assert out["success_rate"] >= 0.9 and out["mean_fill"] >= 0.85
    assert out["mean_return"] > 80  # of at most 100


@pytest.mark.slow
@pytest.mark.parametrize("setting", ["sand", "stone"])
def test_expert_over_200_seeded_episodes(setting):
    out = evaluate_expert(setting, episodes=200, seed=0)
    assert out["success_rate"] >= 0.9 and out["mean_fill"] >= 0.85


def test_random_actions_fail_the_task():
    env = make_bucket_loading_env(num_envs=64, seed=3)
    last = env.rollout(env.horizon, break_when_any_done=False)["next"][:, -1]
    assert last["success"].float().mean() < 0.1 and last["fill_rate"].mean() < 0.3


def test_expert_is_batched_picklable_and_reproducible():
    env = make_bucket_loading_env(num_envs=5, seed=0)
    td = env.reset()
    for _ in range(3):
        td = step_mdp(env.step(BucketLoadingExpert(env)(td)))
    expert = BucketLoadingExpert(env, noise=0.2, seed=4)
    clone = pickle.loads(pickle.dumps(expert))
    a, b = expert(td.clone())["action"], clone(td.clone())["action"]
    assert a.shape == (5, 3) and torch.equal(a, b)
    assert a.abs().max() <= 1.0
    clean = BucketLoadingExpert(env)(td.clone())["action"]
    assert 0.05 < (a - clean).std() < 0.3  # noise of std 0.2 (clipped at the bounds)
    assert not any(isinstance(v, type(env)) for v in vars(expert).values())


def test_expert_rejects_negative_noise():
    with pytest.raises(DrlrError, match="noise"):
        BucketLoadingExpert(None, noise=-0.1)


def test_expert_runs_in_a_spawned_collector_worker():
    from torchrl.collectors import MultiSyncCollector

    from drlr.envs.factory import EnvFactory

    factory = EnvFactory({"name": "bucket_loading", "setting": "sand"}, num_envs=4, seed=0)
    expert = BucketLoadingExpert(None, noise=0.05, seed=1)
    collector = MultiSyncCollector([factory], expert, frames_per_batch=600, total_frames=600)
    try:
        batch = next(iter(collector))
    finally:
        collector.shutdown()
    last = batch["next"][..., -1]  # [workers, envs] at the final step
    assert batch.shape[-1] == 150 and last["success"].all()
    assert last["fill_rate"].mean() >= 0.85
