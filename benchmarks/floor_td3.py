"""Raw-PyTorch TD3-ensemble floors of ``drlr bench``: ``floor_td3`` and, with ``--reference``,
``floor_ibrl`` (for ``ibrl`` and ``drlr_td3``).

It mirrors ``configs/algo/ibrl.yaml``: a deterministic tanh actor
(``actor_net``: 256-256 ReLU, dropout 0.1 while training), an ensemble of ``num_qvalue_nets``
LayerNorm critics (Linear -> LayerNorm -> ReLU per hidden layer, no dropout) held as stacked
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

Prints ``BENCH_RESULT {json}``; run by ``drlr bench`` (see ``floor_sac.py`` for a manual call).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from floor_common import (
    PartTimers,
    RingBuffer,
    clip_and_step,
    parse_args,
    report,
    run_loop,
    setup,
    soft_update,
)
from torch import nn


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


class CriticEnsemble(nn.Module):
    """``n`` LayerNorm MLP critics as stacked weights: ``forward(x [B, in]) -> [n, B, 1]``."""

    def __init__(self, n: int, in_dim: int, hidden: list[int]) -> None:
        super().__init__()
        sizes = [in_dim, *hidden, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        self.ln_w = nn.ParameterList()
        self.ln_b = nn.ParameterList()
        for i in range(len(sizes) - 1):
            bound = 1 / math.sqrt(sizes[i])  # nn.Linear's default init
            self.weights.append(
                nn.Parameter(torch.empty(n, sizes[i], sizes[i + 1]).uniform_(-bound, bound))
            )
            self.biases.append(
                nn.Parameter(torch.empty(n, 1, sizes[i + 1]).uniform_(-bound, bound))
            )
            if i < len(sizes) - 2:
                self.ln_w.append(nn.Parameter(torch.ones(n, 1, sizes[i + 1])))
                self.ln_b.append(nn.Parameter(torch.zeros(n, 1, sizes[i + 1])))
        self.n = n

    def forward(self, x: torch.Tensor, detach: bool = False) -> torch.Tensor:
        d = (lambda p: p.detach()) if detach else (lambda p: p)  # noqa: E731
        h = x.unsqueeze(0).expand(self.n, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(d(b), h, d(w))
            if i < last:
                h = F.layer_norm(h, h.shape[-1:]) * d(self.ln_w[i]) + d(self.ln_b[i])
                h = F.relu(h)
        return h


def main() -> None:
    args = parse_args("raw-PyTorch TD3 critic-ensemble floor")
    task, _, algo = setup(args)
    obs_dim, act_dim = task.obs_dim, task.act_dim
    anet, cnet = algo["actor_net"], algo["critic_net"]
    dropout = float(anet.get("dropout") or 0.0)
    actor = Actor(obs_dim, act_dim, list(anet["hidden"]), dropout, task.low, task.high)
    actor_target = Actor(obs_dim, act_dim, list(anet["hidden"]), dropout, task.low, task.high)
    actor_target.load_state_dict(actor.state_dict())
    n_q = int(algo["num_qvalue_nets"])
    critics = CriticEnsemble(n_q, obs_dim + act_dim, list(cnet["hidden"]))
    critic_target = CriticEnsemble(n_q, obs_dim + act_dim, list(cnet["hidden"]))
    critic_target.load_state_dict(critics.state_dict())
    for t in (actor_target, critic_target):
        t.requires_grad_(False)
    source = [*critics.parameters(), *actor.parameters()]
    target = [*critic_target.parameters(), *actor_target.parameters()]
    critic_params, actor_params = list(critics.parameters()), list(actor.parameters())
    critic_opt = torch.optim.Adam(critic_params, lr=algo["critic_lr"], fused=True)
    actor_opt = torch.optim.Adam(actor_params, lr=algo["actor_lr"], fused=True)
    gamma, tau, clip = float(algo["gamma"]), float(algo["tau"]), algo.get("grad_clip")
    batch_size, utd = int(algo["batch_size"]), max(1, round(float(algo["utd"])))
    interval = int(algo.get("actor_update_interval", 1))
    num_min = min(int(algo.get("num_min", 2)), n_q)
    expl, noise_std, noise_clip = (
        float(algo["exploration_std"]),
        float(algo["policy_noise"]),
        float(algo["noise_clip"]),
    )
    low, high = torch.as_tensor(task.low), torch.as_tensor(task.high)
    mu = None
    if args.reference:
        mu = Actor(obs_dim, act_dim, list(anet["hidden"]), 0.0, task.low, task.high).eval()
        mu.requires_grad_(False)
    buffer = RingBuffer(args.capacity, obs_dim, act_dim, args.seed)
    timers = PartTimers()
    count = [0]

    def act(obs):
        actor.eval()
        with torch.no_grad():
            a = actor(torch.from_numpy(obs))
            a = torch.maximum(torch.minimum(a + expl * torch.randn_like(a), high), low)
            if mu is not None:
                o = torch.from_numpy(obs).reshape(1, -1)
                a = prefer_reference(a.reshape(1, -1), mu(o), o).reshape(a.shape)
        actor.train()
        return a.numpy()

    def prefer_reference(a_rl, a_mu, obs):
        """IBRL's choice per row: the action a random pair of Q' scores higher."""
        pair = torch.randperm(n_q)[:num_min]
        q_rl = critic_target(torch.cat([obs, a_rl], -1))[pair].min(0).values
        q_mu = critic_target(torch.cat([obs, a_mu], -1))[pair].min(0).values
        return torch.where(q_mu > q_rl, a_mu, a_rl)

    def one_update() -> None:
        with timers("replay"):
            o, a, r, o2, term = buffer.sample(batch_size)
        actor_step = count[0] % interval == 0
        with timers("loss_forward"):
            with torch.no_grad():
                a2 = actor_target(o2)
                eps = (noise_std * torch.randn_like(a2)).clamp(-noise_clip, noise_clip)
                a2 = torch.maximum(torch.minimum(a2 + eps, high), low)
                q2 = critic_target(torch.cat([o2, a2], -1))
                pair = torch.randperm(n_q)[:num_min]
                if mu is not None:  # IBRL: select with one pair, evaluate with a fresh one
                    q2_mu = critic_target(torch.cat([o2, mu(o2)], -1))
                    use_mu = q2_mu[pair].min(0).values > q2[pair].min(0).values
                    q2 = torch.where(use_mu, q2_mu, q2)
                    pair = torch.randperm(n_q)[:num_min]
                y = r + gamma * (1 - term) * q2[pair].min(0).values
            q = critics(torch.cat([o, a], -1))
            total = (q - y).pow(2).mean()
            if actor_step:
                q_pi = critics(torch.cat([o, actor(o)], -1), detach=True)
                total = total - q_pi.mean()
        with timers("backward"):
            total.backward()
        with timers("optimiser"):
            clip_and_step(critic_opt, critic_params, clip)
            if actor_step:
                clip_and_step(actor_opt, actor_params, clip)
            critic_opt.zero_grad(set_to_none=True)
            actor_opt.zero_grad(set_to_none=True)
        with timers("target_update"):
            soft_update(target, source, tau)
        count[0] += 1

    def update() -> None:
        for _ in range(utd):
            one_update()

    program = "floor_ibrl" if mu is not None else "floor_td3"
    report(run_loop(args, task, buffer, act, update, timers, program))


if __name__ == "__main__":
    main()
