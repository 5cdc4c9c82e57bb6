"""The bucket-loading episode rule and failure cost: the return orders the scripted behaviours as
the task does (docs/envs/bucket_loading.md, "Episode rule and failure cost")."""

import pytest
import torch

from drlr.envs.bucket_loading import make_bucket_loading_env
from drlr.envs.bucket_loading_expert import BucketLoadingExpert
from drlr.envs.bucket_policies import POLICY_NAMES, scripted_returns

# Smallest accepted gap between neighbours of the order, of a best return of 100 (measured over
# 200 episodes, seed 0: 21 expert - half fill, 78 half fill - empty lift, 49 empty lift - idle).
MIN_MARGIN = 10.0


@pytest.mark.parametrize("setting", ["sand", "stone"])
def test_expert_beats_half_fill_beats_empty_lift_beats_idle(setting):
    out = scripted_returns(setting, episodes=32, seed=1)
    returns = [out[name]["return"] for name in POLICY_NAMES]
    margins = [a - b for a, b in zip(returns, returns[1:], strict=False)]
    assert min(margins) > MIN_MARGIN, dict(zip(POLICY_NAMES, returns, strict=True))
    discounted = [out[name]["discounted_return"] for name in POLICY_NAMES]
    assert discounted == sorted(discounted, reverse=True)  # the order holds at gamma 0.99 too
    assert out["expert"]["success"] == 1.0 and out["half_fill"]["success"] == 1.0
    assert 0.5 < out["half_fill"]["fill"] < 0.65 and out["empty_lift"]["fill"] == 0.0
    assert out["empty_lift"]["end_pose_error"] < 0.01  # it does reach the end pose
    assert out["empty_lift"]["return"] < 0.1 * out["expert"]["return"]  # no longer a lure


def test_a_failed_partial_fill_still_beats_an_empty_lift():
    """Among failures the return still grows with the fill (the R_f paid in the window)."""
    out = scripted_returns("sand", episodes=32, seed=2, names=("fill_0.4", "empty_lift"))
    assert out["fill_0.4"]["success"] < 0.1 and out["fill_0.4"]["fill"] > 0.4
    assert out["fill_0.4"]["return"] > out["empty_lift"]["return"] + MIN_MARGIN


def test_papers_failure_cost_leaves_the_empty_lift_at_40_percent_of_the_expert():
    out = scripted_returns(
        "sand", episodes=16, seed=3, names=("expert", "empty_lift"), fail_cost=10
    )
    assert out["empty_lift"]["return"] == pytest.approx(39.0, abs=0.5)
    assert out["empty_lift"]["return"] > 0.35 * out["expert"]["return"]


def test_success_is_the_outcome_set_at_the_last_step_only():
    env = make_bucket_loading_env(num_envs=8, seed=4, setting="sand")
    with torch.no_grad():
        nxt = env.rollout(env.horizon, BucketLoadingExpert(), break_when_any_done=False)["next"]
    assert nxt["success"][:, -1].all() and not nxt["success"][:, :-1].any()
    assert nxt["terminated"][:, -1].all()


def test_shipped_demos_follow_the_default_rule():
    from drlr.data import load_demos
    from drlr.run.assembly import shipped_demos

    env = make_bucket_loading_env(num_envs=1, seed=0)
    obs_shape, act_shape = env.observation_spec["observation"].shape[1:], (3,)
    demos = load_demos(shipped_demos("bucket_loading"), obs_shape, act_shape)
    ends = demos["next", "terminated"].squeeze(-1)
    assert demos.shape[0] == 1500 and int(ends.sum()) == 10  # 10 episodes ending terminated
    assert not demos["next", "truncated"].any()
    assert (demos["next", "reward"].squeeze(-1)[ends] > 1.5).all()  # every one a success
    assert demos["next", "observation"][ends, 4].eq(1.0).all()  # t / horizon = 1 at the end
