"""The open-drawer episode rule makes success the return's optimum: scripted behaviours, real
MuJoCo, dense and sparse reward (docs/envs/open_drawer.md, "Episode rule")."""

# ruff: noqa: E402  (MUJOCO_GL must be set before mujoco is imported)
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
import torch

from drlr.envs.open_drawer_policies import POLICY_NAMES, scripted_returns

# Smallest accepted gap between neighbours of the order (measured seed 0: >= 144 sparse, >= 420
# dense; each behaviour earns 500 steps of its own per-step reward, so the gaps are wide).
MIN_MARGIN = 50.0


@pytest.mark.parametrize("reward", ["dense", "sparse"])
def test_opening_fully_is_the_best_scripted_behaviour(reward):
    out = scripted_returns(reward=reward, episodes=1, seed=0)
    returns = [out[name]["return"] for name in POLICY_NAMES]
    margins = [a - b for a, b in zip(returns, returns[1:], strict=False)]
    assert min(margins) > MIN_MARGIN, dict(zip(POLICY_NAMES, returns, strict=True))
    discounted = [out[name]["discounted_return"] for name in POLICY_NAMES]
    assert discounted == sorted(discounted, reverse=True)  # the order holds at gamma 0.99 too
    assert out["open_fully"]["success"] == 1.0 and out["open_fully"]["final_opening"] > 0.39
    assert out["open_0.3"]["success"] == 0.0
    assert out["open_0.3"]["final_opening"] == pytest.approx(0.3, abs=0.01)
    assert all(out[name]["length"] == 500 for name in POLICY_NAMES)  # success does not end it


def test_the_original_terminate_rule_prefers_not_succeeding():
    """Why it is not the default: success ends the episode, holding 0.3 m open earns more."""
    out = scripted_returns(success_rule="terminate", names=("open_fully", "open_0.3"))
    assert out["open_fully"]["success"] == 1.0 and out["open_fully"]["length"] < 400
    assert out["open_0.3"]["return"] > 2 * out["open_fully"]["return"]


def test_shipped_demos_hold_the_drawer_open_to_the_episode_end():
    from drlr.data import load_demos
    from drlr.run.assembly import shipped_demos

    demos = load_demos(shipped_demos("open_drawer"), (23,), (9,))
    assert demos.shape[0] == 30 * 500 and not demos["next", "terminated"].any()
    last = demos["next", "truncated"].squeeze(-1)
    assert int(last.sum()) == 30
    opening = demos["next", "observation"][:, 21]
    peak = torch.zeros(30).scatter_reduce(0, demos["episode"], opening, "amax")
    assert (peak > 0.39).all()  # every episode succeeded
    final = opening[last]  # the noisy expert holds it open to the end (one slipped to 0.33 m)
    assert (final > 0.3).all() and final.mean() > 0.39
