"""Scripted reference behaviours of the open-drawer task, to check what its returns reward.

Under a sound episode rule the return orders them as the task does (docs/envs/open_drawer.md):
``open_fully`` (the scripted expert: open the drawer to its end stop and hold it) > ``open_0.3``
(open it 0.3 m, short of success, and hold) > ``hover`` (go to the handle, fingers open, and stay)
> ``stay_away`` (zero actions: the arm holds its start pose). ``benchmarks/check_task_rules.py``
prints their returns; ``tests/test_open_drawer_rules.py`` asserts the order.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from drlr.envs.open_drawer import ACT_DIM, HORIZON, OpenDrawerEnv
from drlr.envs.open_drawer_expert import FINGER_OPEN, OpenDrawerExpert

POLICY_NAMES = ("open_fully", "open_0.3", "hover", "stay_away")


class HoverAtHandle(OpenDrawerExpert):
    """The expert's reach (pre-grasp, align, approach), then it stays at the handle, fingers open."""

    def _phase_goal(self, tcp, rot, handle, fingers) -> tuple[np.ndarray, float]:
        goal, _ = super()._phase_goal(tcp, rot, handle, np.full(2, FINGER_OPEN))
        return goal, FINGER_OPEN


class StayAway(TensorDictModuleBase):
    """Zero actions: the accumulated joint targets, hence the arm, stay at the start pose."""

    in_keys = ["joint_pos"]
    out_keys = ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        shape = (*tensordict.batch_size, ACT_DIM)
        return tensordict.set("action", torch.zeros(shape, device=tensordict.device))


def make_policy(name: str, env: OpenDrawerEnv) -> TensorDictModuleBase:
    """The scripted behaviour ``name``: one of :data:`POLICY_NAMES`, or ``open_<m>`` for the expert
    that holds the drawer ``m`` metres open."""
    if name == "open_fully":
        return OpenDrawerExpert(env)
    if name.startswith("open_"):
        return OpenDrawerExpert(env, max_opening=float(name.removeprefix("open_")))
    if name == "hover":
        return HoverAtHandle(env)
    if name == "stay_away":
        return StayAway()
    raise ValueError(f"unknown scripted policy {name!r}: use one of {POLICY_NAMES}")


def scripted_returns(
    reward: str = "dense",
    success_rule: str = "absorbing",
    episodes: int = 1,
    seed: int = 0,
    names: tuple[str, ...] = POLICY_NAMES,
    gamma: float = 0.99,
) -> dict[str, dict[str, float]]:
    """Mean return (undiscounted, and discounted by ``gamma``), success rate, final opening and
    length of the scripted behaviours ``names``.

    ``episodes`` seeded resets (seed ``seed``, batched in one env) per behaviour, each run until
    the episode ends (500 steps, or success under ``success_rule="terminate"``).
    """
    out = {}
    for name in names:
        env = OpenDrawerEnv(num_envs=episodes, seed=seed, reward=reward, success_rule=success_rule)
        try:
            roll = env.rollout(HORIZON, make_policy(name, env), break_when_any_done=False)
        finally:
            env.close()
        nxt = roll["next"].reshape(episodes, -1) if episodes > 1 else roll["next"][None]
        out[name] = _summary(nxt, gamma)
    return out


def _summary(nxt: TensorDictBase, gamma: float) -> dict[str, float]:
    """Per-episode return up to (and including) each episode's first done step, then averaged."""
    done = nxt["done"].squeeze(-1)
    end = done.float().argmax(-1)  # the first done step (every episode ends by step 500)
    steps = torch.arange(done.shape[-1])
    alive = (steps[None] <= end[:, None]).float()
    rows = torch.arange(done.shape[0])
    reward = nxt["reward"].squeeze(-1) * alive
    return {
        "return": float(reward.sum(-1).mean()),
        "discounted_return": float((reward * gamma ** steps.float()).sum(-1).mean()),
        "success": float(nxt["success"][rows, end].float().mean()),
        "final_opening": float(nxt["drawer_opening"][rows, end].mean()),
        "length": float((end + 1).float().mean()),
    }
