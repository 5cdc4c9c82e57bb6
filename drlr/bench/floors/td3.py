"""Raw-PyTorch TD3-ensemble floors of ``drlr bench``: ``floor_td3`` (for ``td3``) and, with
``--reference``, ``floor_ibrl`` (for ``ibrl`` and ``drlr_td3``).

It mirrors ``configs/algo/ibrl.yaml`` (``floor_ibrl``) and ``configs/algo/td3.yaml``
(``floor_td3``): a deterministic tanh actor (``actor_net``: ReLU layers, with ``dropout`` while
training if the config sets it), an ensemble of ``num_qvalue_nets`` critics (Linear ->
LayerNorm, if ``critic_net.layer_norm`` -> ReLU per hidden layer, no dropout) held as stacked
weights and evaluated with one batched matmul per layer, target copies of both, a numpy ring
buffer, one env, Gaussian exploration noise (``exploration_std``). Per gradient step
(``utd`` per env frame, ``batch_size`` uniform rows):

- target ``y = r + gamma (1 - terminated) min_{k in K} Q'_k(s', clip(mu'(s') + eps))``,
  eps ~ N(0, policy_noise) clipped to +-noise_clip, K a random subset of ``num_min`` members;
- critic loss: the mean over members of ``mean (Q_k(s, a) - y)^2``;
- every ``actor_update_interval`` steps, the actor loss ``-mean_k mean Q_k(s, mu(s))`` through
  detached critic weights (one backward of the sum);
- gradient-norm clip per optimiser (``grad_clip``), Adam, a fused soft update of both targets.

With ``--reference`` (``floor_ibrl``) it also does IBRL's work for a frozen reference policy mu
(the actor's shape, no dropout, random weights: the floor times, it does not learn): acting picks
pi's noisy action or mu(s), whichever Q' (min over a random pair) scores higher; the target
bootstraps with the action a random pair of Q' scores higher among clip(mu'(s') + eps) and mu(s'),
evaluated by a fresh pair (IBRL's ``q_agent.py``; drlr's ``rule=ibrl``).

Prints ``BENCH_RESULT {json}``; run by ``drlr bench`` (see :mod:`drlr.bench.floors.sac` for a
manual call).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

from drlr.bench.floors.common import (
    FloorProgram,
    StackedMLP,
    clip_and_step,
    parse_args,
    run_loop,
    setup,
    soft_update,
)
from drlr.bench.result import report


class Actor(nn.Module):
    """mu(s) in [low, high]: Linear -> ReLU -> Dropout per hidden layer, tanh head."""

    def __init__(self, obs_dim, act_dim, hidden: list[int], dropout: float, low, high) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = obs_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            if dropout:
                layers.append(nn.Dropout(dropout))
            width = h
        layers.append(nn.Linear(width, act_dim))
        self.net = nn.Sequential(*layers)
        low, high = torch.as_tensor(low), torch.as_tensor(high)
        self.register_buffer("center", (high + low) / 2)
        self.register_buffer("half_range", (high - low) / 2)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.center + self.half_range * torch.tanh(self.net(obs))


class TD3Floor(FloorProgram):
    """The TD3-ensemble floor, with IBRL's reference-policy work when ``reference``."""

    program = "floor_td3"

    def __init__(
        self, task, algo: Mapping[str, Any], capacity: int, seed: int, reference: bool = False
    ) -> None:
        super().__init__(task, algo, capacity, seed)
        obs_dim, act_dim, low, high = self.obs_dim, self.act_dim, self.low, self.high
        anet, cnet = algo["actor_net"], algo["critic_net"]
        hidden = list(anet["hidden"])
        dropout = float(anet.get("dropout") or 0.0)
        self.actor = Actor(obs_dim, act_dim, hidden, dropout, low, high)
        self.actor_target = Actor(obs_dim, act_dim, hidden, dropout, low, high)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.n_q = n_q = int(algo["num_qvalue_nets"])
        layer_norm = bool(cnet.get("layer_norm", False))
        self.critics = StackedMLP(n_q, obs_dim + act_dim, list(cnet["hidden"]), 1, layer_norm)
        self.critic_target = StackedMLP(n_q, obs_dim + act_dim, list(cnet["hidden"]), 1, layer_norm)
        self.critic_target.load_state_dict(self.critics.state_dict())
        for t in (self.actor_target, self.critic_target):
            t.requires_grad_(False)
        self.source = [*self.critics.parameters(), *self.actor.parameters()]
        self.target = [*self.critic_target.parameters(), *self.actor_target.parameters()]
        self.critic_params = list(self.critics.parameters())
        self.actor_params = list(self.actor.parameters())
        self.critic_opt = torch.optim.Adam(self.critic_params, lr=algo["critic_lr"], fused=True)
        self.actor_opt = torch.optim.Adam(self.actor_params, lr=algo["actor_lr"], fused=True)
        self.interval = int(algo.get("actor_update_interval", 1))
        self.num_min = min(int(algo.get("num_min", 2)), n_q)
        self.expl = float(algo["exploration_std"])
        self.noise_std, self.noise_clip = float(algo["policy_noise"]), float(algo["noise_clip"])
        self.low_t, self.high_t = torch.as_tensor(low), torch.as_tensor(high)
        self.mu = None
        if reference:
            self.mu = Actor(obs_dim, act_dim, hidden, 0.0, low, high).eval()
            self.mu.requires_grad_(False)
            self.program = "floor_ibrl"

    def _clip(self, a: torch.Tensor) -> torch.Tensor:
        return torch.maximum(torch.minimum(a, self.high_t), self.low_t)

    def act(self, obs):
        self.actor.eval()
        with torch.no_grad():
            a = self.actor(torch.from_numpy(obs))
            a = self._clip(a + self.expl * torch.randn_like(a))
            if self.mu is not None:
                o = torch.from_numpy(obs).reshape(1, -1)
                a = self.prefer_reference(a.reshape(1, -1), self.mu(o), o).reshape(a.shape)
        self.actor.train()
        return a.numpy()

    def prefer_reference(self, a_rl, a_mu, obs):
        """IBRL's choice per row: the action a random pair of Q' scores higher."""
        pair = torch.randperm(self.n_q)[: self.num_min]
        q_rl = self.critic_target(torch.cat([obs, a_rl], -1))[pair].min(0).values
        q_mu = self.critic_target(torch.cat([obs, a_mu], -1))[pair].min(0).values
        return torch.where(q_mu > q_rl, a_mu, a_rl)

    def one_update(self) -> None:
        timers, n_q, num_min = self.timers, self.n_q, self.num_min
        with timers("replay"):
            batch = self.buffer.sample(self.batch_size)
        o, o2 = batch["obs"], batch["next_obs"]
        actor_step = self.count % self.interval == 0
        with timers("loss_forward"):
            with torch.no_grad():
                a2 = self.actor_target(o2)
                eps = (self.noise_std * torch.randn_like(a2)).clamp(
                    -self.noise_clip, self.noise_clip
                )
                a2 = self._clip(a2 + eps)
                q2 = self.critic_target(torch.cat([o2, a2], -1))
                pair = torch.randperm(n_q)[:num_min]
                if self.mu is not None:  # IBRL: select with one pair, evaluate with a fresh one
                    q2_mu = self.critic_target(torch.cat([o2, self.mu(o2)], -1))
                    use_mu = q2_mu[pair].min(0).values > q2[pair].min(0).values
                    q2 = torch.where(use_mu, q2_mu, q2)
                    pair = torch.randperm(n_q)[:num_min]
                y = (
                    batch["reward"]
                    + self.gamma * (1 - batch["terminated"]) * q2[pair].min(0).values
                )
            q = self.critics(torch.cat([o, batch["action"]], -1))
            total = (q - y).pow(2).mean()
            if actor_step:
                q_pi = self.critics(torch.cat([o, self.actor(o)], -1), detach=True)
                total = total - q_pi.mean()
        with timers("backward"):
            total.backward()
        with timers("optimiser"):
            clip_and_step(self.critic_opt, self.critic_params, self.clip)
            if actor_step:
                clip_and_step(self.actor_opt, self.actor_params, self.clip)
            self.critic_opt.zero_grad(set_to_none=True)
            self.actor_opt.zero_grad(set_to_none=True)
        with timers("target_update"):
            soft_update(self.target, self.source, self.tau)


def _args(p) -> None:
    p.add_argument(
        "--reference", action="store_true", help="also do IBRL's reference-policy work (floor_ibrl)"
    )


def main(argv=None) -> None:
    args = parse_args("raw-PyTorch TD3 critic-ensemble floor", argv, _args)
    task, _, algo = setup(args)
    floor = TD3Floor(task, algo, args.capacity, args.seed, args.reference)
    report(run_loop(args, task, floor))


if __name__ == "__main__":
    main()
