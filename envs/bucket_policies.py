"""Scripted reference behaviours of the bucket-loading task, to check what its returns reward.

Under a sound reward and episode rule the return orders them as the task does
(docs/envs/bucket_loading.md, "Episode rule and failure cost"): ``expert`` (fill ~96 %, end
pose) > ``half_fill`` (the expert switching to curl-and-lift at 50 % fill: ends ~54 % full) >
``empty_lift`` (curl and lift at once: the loader stops short of the pile, end pose, no fill) >
``idle`` (stop at once and hold the start pose). ``fill_<x>`` is the expert switching at fill
``x`` (``fill_0.4`` ends ~44 % full: a failure, between ``half_fill`` and ``empty_lift``). ``benchmarks/check_task_rules.py`` prints their
returns; ``tests/test_bucket_rules.py`` asserts the order.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from drlr.envs.bucket_loading import PHASE_THRESHOLD, BucketLoadingEnv
from drlr.envs.bucket_loading_expert import BucketLoadingExpert

POLICY_NAMES = ("expert", "half_fill", "empty_lift", "idle")
HALF_FILL_SWITCH = 0.5  # fill at which half_fill curls (it keeps filling a little while it curls)


class EmptyLift(TensorDictModuleBase):
    """Curl and lift from the first step: P2&P3 latch before the pile, so the bucket stays empty."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get("observation")
        action = torch.tensor([1.0, -1.0, 0.0], device=obs.device).expand(*obs.shape[:-1], 3)
        return tensordict.set("action", action.clone())


class Idle(TensorDictModuleBase):
    """Latch P2&P3 on the first step (the loader stops), then hold the start pose: boom down on
    its end stop, bucket level."""

    in_keys = ["phase"]
    out_keys = ["action"]

    def __init__(self) -> None:
        super().__init__()
        self.level = BucketLoadingExpert().level

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        phase = tensordict.get("phase")
        bucket = torch.where(phase, self.level, PHASE_THRESHOLD)
        action = torch.cat([-torch.ones_like(bucket), bucket, torch.zeros_like(bucket)], -1)
        return tensordict.set("action", action)


def make_policy(name: str) -> TensorDictModuleBase:
    """The scripted behaviour ``name``: one of :data:`POLICY_NAMES`, or ``fill_<x>``."""
    if name == "expert":
        return BucketLoadingExpert()
    if name == "half_fill":
        return BucketLoadingExpert(switch_fill=HALF_FILL_SWITCH)
    if name.startswith("fill_"):
        return BucketLoadingExpert(switch_fill=float(name.removeprefix("fill_")))
    if name == "empty_lift":
        return EmptyLift()
    if name == "idle":
        return Idle()
    raise ValueError(f"unknown scripted policy {name!r}: use one of {POLICY_NAMES}")


def scripted_returns(
    setting: str = "sand",
    episodes: int = 64,
    seed: int = 0,
    gamma: float = 0.99,
    names: tuple[str, ...] = POLICY_NAMES,
    **task_kwargs,
) -> dict[str, dict[str, float]]:
    """Mean return (undiscounted, and discounted by ``gamma``), success rate and final fill of the
    scripted behaviours ``names`` over ``episodes`` seeded episodes (batched)."""
    out = {}
    for name in names:
        env = BucketLoadingEnv(num_envs=episodes, seed=seed, setting=setting, **task_kwargs)
        with torch.no_grad():
            roll = env.rollout(env.horizon, make_policy(name), break_when_any_done=False)
        nxt = roll["next"]
        reward = nxt["reward"].squeeze(-1)
        discount = gamma ** torch.arange(reward.shape[-1], dtype=reward.dtype)
        out[name] = {
            "return": float(reward.sum(-1).mean()),
            "discounted_return": float((reward * discount).sum(-1).mean()),
            "success": float(nxt["success"][:, -1].float().mean()),
            "fill": float(nxt["fill_rate"][:, -1].mean()),
            "end_pose_error": float(nxt["end_pose_error"][:, -1].mean()),
        }
    return out
