"""Scripted open-drawer expert: it opens the drawer, pickles, and its quality variants degrade it
exactly as documented."""

import pickle

import numpy as np
import pytest
import torch

from drlr import DrlrError
from drlr.envs.open_drawer import OpenDrawerEnv
from drlr.envs.open_drawer_expert import OpenDrawerExpert, evaluate_expert


def test_evaluate_expert_opens_the_drawer():
    result = evaluate_expert(episodes=3, seed=0)
    assert result["episodes"] == 3 and result["success_rate"] == 1.0
    assert 50 < result["mean_steps_to_success"] < 400
    assert result["mean_final_opening"] > 0.39 and result["mean_return"] > 300


@pytest.mark.slow
def test_evaluate_expert_50_seeded_resets():
    result = evaluate_expert(episodes=50, seed=0)
    assert result["success_rate"] >= 0.95


def test_expert_runs_batched_and_pickled():
    env = OpenDrawerEnv(num_envs=2, seed=4)
    expert = pickle.loads(pickle.dumps(OpenDrawerExpert(env)))
    td = env.rollout(400, expert, break_when_any_done=False)
    assert td["next", "success"].any(dim=-2).all()  # both sub-envs opened the drawer
    assert td["action"].abs().max() <= 1.0
    env.close()


def test_same_seed_same_noisy_trajectory():
    def run(seed):
        env = OpenDrawerEnv(seed=seed)
        traj = env.rollout(40, OpenDrawerExpert(env, noise=0.1, seed=seed, quality="noisy"))
        env.close()
        return traj["action"]

    torch.testing.assert_close(run(3), run(3))
    assert not torch.allclose(run(3), run(4))


def test_noisy_and_mixed50_actions():
    env = OpenDrawerEnv(seed=1)
    td = env.reset()
    clean = OpenDrawerExpert(env)(td.clone())["action"]
    noisy = OpenDrawerExpert(env, noise=0.2, seed=0, quality="noisy")(td.clone())["action"]
    diff = (noisy - clean).numpy()
    assert 0.05 < np.std(diff) < 0.3 and noisy.abs().max() <= 1.0

    mixed = OpenDrawerExpert(env, seed=0, quality="mixed50")
    traj = env.rollout(60, mixed, break_when_any_done=False)
    steps = traj["episode_step"].view(-1)
    reference = OpenDrawerExpert(env)
    expert_actions = torch.stack([reference(traj[t].clone())["action"] for t in range(60)])
    same = torch.isclose(traj["action"], expert_actions, atol=1e-5).all(-1)
    assert same[steps % 2 == 1].all() and not same[steps % 2 == 0].any()
    assert int((steps % 2 == 0).sum()) == 30  # exactly half of the transitions are random
    env.close()


def test_bad_expert_arguments():
    with pytest.raises(DrlrError, match="quality"):
        OpenDrawerExpert(quality="perfect")
    with pytest.raises(DrlrError, match="noise"):
        OpenDrawerExpert(quality="noisy", noise=0.0)
