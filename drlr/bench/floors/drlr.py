"""Raw-PyTorch DRLR floor of ``drlr bench`` (``floor_drlr``): SAC plus DRLR's comparison, with
nothing around it.

Everything of :mod:`drlr.bench.floors.sac` (``algo=drlr``'s config: twin critics, batch 128 of
online rows, UTD 1, the env's temperature), plus DRLR's work for a frozen reference policy mu
(Shen & Sloth, eq. action_seclect, eq. target_est_sac), as ``drlr train`` does it
(``losses/bootstrap.py``, ``drlr/selection/selector.py``, ``drlr/data/reference_actions.py``):

- **mu**: the reference's shape from drlr's ``ref`` config for the env (``--ref-json``):
  input standardised with the demo states' mean and std, ``net.hidden`` ReLU layers, a tanh head
  scaled to the action box; ``ensemble`` > 1 members (the drawer's 5) run as stacked weights,
  mu = their mean. Random weights: the floor times, it does not learn.
- **stored mu(s')**: mu is frozen, so, as drlr does, mu(s') is computed once per transition
  when it is stored (one row per env frame here; drlr a collection round at a time) and once for
  every demo transition at the start; every demo transition is also copied into the online
  replay (``prefill_replay: all``).
- **per gradient step**: the online batch (``batch_size`` rows, as ``floor_sac``) and a demo
  batch (``demo_batch_size`` rows: their next states s'_j and stored mu(s'_j)); Q' is the min
  over the twin target critics (a random ``num_min`` of an ensemble, shared by every Q' of the
  step). The batch rule (:meth:`DRLRFloor.bootstrap`): mu wins when
  ``mean_j Q'(s'_j, mu(s'_j)) > mean_i Q'(s'_i, a~_i)``, a~ pi's sample at the online next
  states; the bootstrap action is then mu(s'_i) for every row (Q' evaluated there too), else
  a~ (its Q' reused). The target keeps the RL sample's log-prob either way:
  ``y = r + gamma (1 - terminated) (Q'(s', a*) - alpha log pi(a~|s'))``. Critic, actor and
  temperature losses are SAC's, on the online rows.
- **acting**: pi's sample a, Q'(s, a), the demo value ``mean_j Q'(s_j, mu(s_j))`` on
  ``compare_batch_size`` demo states, refreshed once per collection round (``--round-frames``,
  as drlr's selector after each update round), and mu(s) only when it wins.

The result line adds ``ref_selected``: the fraction of its updates (warm-up and timed) that
bootstrapped with mu (with random weights it says nothing about learning, only how often the
extra Q' pass ran).

Run by ``drlr bench`` (``--demos`` the bench's demo dataset, ``--ref-json`` the env's ``ref``
config; see :mod:`drlr.bench.floors.sac` for a manual call).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from torch import nn

from drlr.bench.floors.common import RingBuffer, StackedMLP, mlp, parse_args, run_loop, setup
from drlr.bench.floors.sac import SACFloor
from drlr.bench.result import report


class ReferenceMLP(nn.Module):
    """mu(s) of drlr's reference shape: standardised input, ReLU MLP, tanh scaled to the box;
    ``members`` > 1 as stacked weights, mu = the members' mean."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], members: int, low, high):
        super().__init__()
        sizes = [obs_dim, *hidden, act_dim]
        self.net = (
            mlp(sizes) if members == 1 else StackedMLP(members, obs_dim, hidden, act_dim, False)
        )
        low, high = torch.as_tensor(low), torch.as_tensor(high)
        self.register_buffer("center", (high + low) / 2)
        self.register_buffer("half_range", (high - low) / 2)
        self.register_buffer("mean", torch.zeros(obs_dim))
        self.register_buffer("std", torch.ones(obs_dim))
        self.stacked = members > 1
        self.requires_grad_(False)

    def fit(self, states: torch.Tensor) -> None:
        """The input standardisation of drlr's BC reference, from the demo states."""
        self.mean.copy_(states.mean(0))
        self.std.copy_(states.std(0).clamp_min(1e-3))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        a = self.center + self.half_range * torch.tanh(self.net((obs - self.mean) / self.std))
        return a.mean(0) if self.stacked else a


def demo_arrays(path: str, env_cfg: Mapping[str, Any], obs_dim: int, act_dim: int):
    """The demo dataset's transitions as the ring buffer's columns (read by drlr's demo loader,
    outside the timed loop)."""
    from drlr.data import load_demos
    from drlr.envs import observation_layout

    td = load_demos(path, (obs_dim,), (act_dim,), observation_layout(env_cfg))
    columns = {
        "obs": td["observation"],
        "action": td["action"],
        "reward": td["next", "reward"],
        "next_obs": td["next", "observation"],
        "terminated": td["next", "terminated"],
    }
    return {k: v.float().reshape(v.shape[0], -1).numpy() for k, v in columns.items()}


class DRLRFloor(SACFloor):
    """:class:`SACFloor` with DRLR's comparison, bootstrap and acting (the module docstring).

    ``demos``: the demo transitions by column (:func:`demo_arrays`); ``ref_cfg``: drlr's ``ref``
    config (``ensemble``, ``net.hidden``).
    """

    program = "floor_drlr"

    def __init__(
        self,
        task,
        algo: Mapping[str, Any],
        capacity: int,
        seed: int,
        demos: Mapping[str, np.ndarray],
        ref_cfg: Mapping[str, Any],
        round_frames: int = 200,
    ) -> None:
        super().__init__(task, algo, capacity, seed)
        hidden = list((ref_cfg.get("net") or {}).get("hidden", [256, 256]))
        members = int(ref_cfg.get("ensemble") or 1)
        self.mu = ReferenceMLP(self.obs_dim, self.act_dim, hidden, members, self.low, self.high)
        demo_obs = torch.as_tensor(demos["obs"])
        self.mu.fit(demo_obs)
        with torch.no_grad():
            next_mu = self.mu(torch.as_tensor(demos["next_obs"])).numpy()
        self.demos = {**demos, "next_mu": next_mu}
        self.demo_buffer = self._demo_buffer(seed + 1)
        self.buffer.extend(self.demos)  # prefill_replay: all
        self.demo_states = demo_obs
        self.demo_rows = int(algo.get("demo_batch_size") or algo.get("compare_batch_size", 128))
        self.compare_rows = int(algo.get("compare_batch_size", 128))
        self.round_frames = round_frames
        self.demo_value = torch.tensor(float("nan"))
        self.acted = 0
        self.updates = self.ref_updates = 0

    def _demo_buffer(self, seed: int) -> RingBuffer:
        n = len(self.demos["obs"])
        buffer = RingBuffer(n, {"next_obs": self.obs_dim, "next_mu": self.act_dim}, seed)
        buffer.extend(self.demos)
        return buffer

    def columns(self) -> dict[str, int]:
        return {**super().columns(), "next_mu": self.act_dim}

    def store(self, obs, action, reward: float, next_obs, terminated: bool) -> None:
        with self.timers("replay"), torch.no_grad():
            next_mu = self.mu(torch.from_numpy(next_obs).unsqueeze(0))[0].numpy()
            self.buffer.add(
                obs=obs,
                action=action,
                reward=reward,
                next_obs=next_obs,
                terminated=terminated,
                next_mu=next_mu,
            )

    def refresh_demo_value(self) -> None:
        """mean Q'(s_j, mu(s_j)) over ``compare_batch_size`` demo states drawn now (acting)."""
        idx = torch.randint(self.demo_states.shape[0], (self.compare_rows,))
        demo = self.demo_states[idx]
        self.demo_value = self.target_q(demo, self.mu(demo), self.heads()).mean()

    def act(self, obs):
        with torch.no_grad():
            if self.acted % self.round_frames == 0:
                self.refresh_demo_value()
            self.acted += 1
            o = torch.from_numpy(obs).unsqueeze(0)
            action, _ = self.policy(o)
            if bool(self.demo_value > self.target_q(o, action, self.heads())[0, 0]):
                action = self.mu(o)
        return action[0].numpy()

    def sample(self) -> dict[str, torch.Tensor]:
        batch = self.buffer.sample(self.batch_size)
        demo = self.demo_buffer.sample(self.demo_rows)
        return {**batch, "demo_next_obs": demo["next_obs"], "demo_next_mu": demo["next_mu"]}

    def bootstrap(
        self, batch: dict[str, torch.Tensor], a_rl: torch.Tensor, heads=None
    ) -> tuple[torch.Tensor, torch.Tensor, bool]:
        """DRLR's batch rule at the online next states: ``(a* [B, A], Q'(s', a*) [B, 1], mu won)``."""
        o2 = batch["next_obs"]
        q_rl = self.target_q(o2, a_rl, heads)
        q_ref = self.target_q(batch["demo_next_obs"], batch["demo_next_mu"], heads).mean()
        if not bool(q_ref > q_rl.mean()):  # one host read, as drlr's loss on a CPU
            return a_rl, q_rl, False
        return batch["next_mu"], self.target_q(o2, batch["next_mu"], heads), True

    def next_value(self, batch: dict[str, torch.Tensor], a_rl: torch.Tensor) -> torch.Tensor:
        _, q_next, use_ref = self.bootstrap(batch, a_rl, self.heads())
        self.updates += 1
        self.ref_updates += use_ref
        return q_next

    def result_extras(self) -> dict[str, Any]:
        return {"ref_selected": self.ref_updates / max(1, self.updates)}


def _args(p) -> None:
    p.add_argument("--demos", required=True, help="the demo dataset (.npz or a Minari folder)")
    p.add_argument("--ref-json", required=True, help="drlr's ref config for the env, JSON")
    p.add_argument("--round-frames", type=int, default=200, help="frames per collection round")


def main(argv=None) -> None:
    args = parse_args("raw-PyTorch DRLR floor", argv, _args)
    task, env_cfg, algo = setup(args)
    demos = demo_arrays(args.demos, env_cfg, task.obs_dim, task.act_dim)
    floor = DRLRFloor(
        task, algo, args.capacity, args.seed, demos, json.loads(args.ref_json), args.round_frames
    )
    report(run_loop(args, task, floor))


if __name__ == "__main__":
    main()
