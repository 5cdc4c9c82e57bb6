"""Raw-PyTorch SAC floor of ``drlr bench`` (``floor_sac``): the SAC update drlr runs, with nothing
around it.

Plain ``nn.Linear`` nets (``algo.actor_net`` / ``algo.critic_net`` hidden widths, ReLU), twin
critics with their own target copies, a tanh-squashed Gaussian policy, learned (or fixed)
temperature, a numpy ring buffer, one env, ``algo.utd`` gradient steps per env frame on
``algo.batch_size`` uniform rows. Per step the same maths as TorchRL's ``SACLoss`` (v2, no value
net) in drlr's ``AlgorithmStepper``:

- target ``y = r + gamma (1 - terminated) (min_k Q'_k(s', a') - alpha log pi(a'|s'))``, a' ~ pi(s')
  (:meth:`SACFloor.target`; :meth:`SACFloor.next_value` is the ``min_k Q'_k(s', a')`` that
  :mod:`drlr.bench.floors.drlr` replaces);
- critic loss ``0.5 sum_k mean (Q_k(s, a) - y)^2``;
- actor loss ``mean(alpha log pi(a~|s) - min_k Q_k(s, a~))`` through detached critic weights;
- temperature loss ``-mean(log_alpha (log pi(a~|s) + target_entropy))``;
- one backward of the sum, gradient-norm clip per optimiser (``algo.grad_clip``), three Adam steps,
  a fused soft update of the target critics (``algo.tau``).

Run by ``drlr bench``; by hand::

    python -m drlr.bench.floors.sac --env-json '{"name": "HalfCheetah-v5"}' --algo-json "$(python -c \
        'import json; from drlr.config import compose, plain; print(json.dumps(plain(compose(["algo=sac",
        "algo.alpha_init=1.0", "algo.fixed_alpha=false"]).algo)))')"

(the temperature given: the bench resolves the config's null from the env's ``task_defaults``);
prints ``BENCH_RESULT {json}`` (env steps/s, CPU ms per step, per-part ms per step).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from drlr.bench.floors.common import (
    FloorProgram,
    clip_and_step,
    mlp,
    parse_args,
    run_loop,
    setup,
    soft_update,
)
from drlr.bench.result import report

LOG2 = math.log(2.0)
SCALE_BIAS = math.log(math.e - 1.0)  # TorchRL's biased softplus: softplus(0 + bias) = 1


def forward_detached(net: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``net(x)`` with the weights detached (gradients reach x only)."""
    for layer in net:
        x = (
            F.linear(x, layer.weight.detach(), layer.bias.detach())
            if isinstance(layer, nn.Linear)
            else layer(x)
        )
    return x


class Policy(nn.Module):
    """Tanh-squashed Gaussian over the action box [low, high]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], low, high) -> None:
        super().__init__()
        self.net = mlp([obs_dim, *hidden, 2 * act_dim])
        low, high = torch.as_tensor(low), torch.as_tensor(high)
        self.register_buffer("center", (high + low) / 2)
        self.register_buffer("half_range", (high - low) / 2)

    def forward(self, obs: torch.Tensor, deterministic: bool = False):
        loc, raw = self.net(obs).chunk(2, -1)
        if deterministic:
            return self.center + self.half_range * torch.tanh(loc), None
        scale = F.softplus(raw + SCALE_BIAS) + 1e-4
        noise = torch.randn_like(loc)
        u = loc + scale * noise
        log_prob = (-0.5 * noise.pow(2) - scale.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = (
            log_prob - (2 * (LOG2 - u - F.softplus(-2 * u))).sum(-1) - self.half_range.log().sum()
        )
        return self.center + self.half_range * torch.tanh(u), log_prob


class SACFloor(FloorProgram):
    """SAC's nets, optimisers and gradient step (the maths of the module docstring)."""

    program = "floor_sac"

    def __init__(self, task, algo: Mapping[str, Any], capacity: int, seed: int) -> None:
        super().__init__(task, algo, capacity, seed)
        obs_dim, act_dim = self.obs_dim, self.act_dim
        critic_hidden = list(algo["critic_net"]["hidden"])
        self.policy = Policy(
            obs_dim, act_dim, list(algo["actor_net"]["hidden"]), self.low, self.high
        )
        n_q = int(algo.get("num_qvalue_nets", 2))
        self.critics = [mlp([obs_dim + act_dim, *critic_hidden, 1]) for _ in range(n_q)]
        self.targets = [mlp([obs_dim + act_dim, *critic_hidden, 1]) for _ in range(n_q)]
        for t, c in zip(self.targets, self.critics, strict=True):
            t.load_state_dict(c.state_dict())
            t.requires_grad_(False)
        self.critic_params = [p for c in self.critics for p in c.parameters()]
        self.target_params = [p for t in self.targets for p in t.parameters()]
        self.log_alpha = torch.tensor(math.log(float(algo["alpha_init"])), requires_grad=True)
        self.fixed_alpha = bool(algo["fixed_alpha"])
        te = algo.get("target_entropy", "auto")
        self.target_entropy = (
            -act_dim / 2 if te == "half" else -act_dim if te == "auto" else float(te)
        )
        self.critic_opt = torch.optim.Adam(self.critic_params, lr=algo["critic_lr"], fused=True)
        self.actor_opt = torch.optim.Adam(self.policy.parameters(), lr=algo["actor_lr"], fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=algo["alpha_lr"], fused=True)
        self.interval = int(algo.get("actor_update_interval", 1))
        self.num_min = min(int(algo.get("num_min", n_q)), n_q)

    def act(self, obs):
        with torch.no_grad():
            action, _ = self.policy(torch.from_numpy(obs))
        return action.numpy()

    def heads(self) -> torch.Tensor | None:
        """The target critics the bootstrap reduces over: all (None), or a random ``num_min``."""
        n = len(self.targets)
        return None if self.num_min >= n else torch.randperm(n)[: self.num_min]

    def target_q(self, obs: torch.Tensor, action: torch.Tensor, heads=None) -> torch.Tensor:
        """Q'(s, a) ``[B, 1]``: the min over the target critics (those in ``heads``)."""
        x = torch.cat([obs, action], -1)
        nets = self.targets if heads is None else [self.targets[int(i)] for i in heads]
        return torch.stack([t(x) for t in nets]).min(0).values

    def sample(self) -> dict[str, torch.Tensor]:
        """The rows of one gradient step."""
        return self.buffer.sample(self.batch_size)

    def next_value(self, batch: dict[str, torch.Tensor], a_rl: torch.Tensor) -> torch.Tensor:
        """The bootstrap's Q' at s' ``[B, 1]``: SAC's, at pi's sample ``a_rl``."""
        return self.target_q(batch["next_obs"], a_rl, self.heads())

    def target(self, batch: dict[str, torch.Tensor], alpha: torch.Tensor) -> torch.Tensor:
        """``y = r + gamma (1 - terminated) (next_value - alpha log pi(a'|s'))`` ``[B, 1]``."""
        with torch.no_grad():
            a2, logp2 = self.policy(batch["next_obs"])
            q2 = self.next_value(batch, a2)
            return batch["reward"] + self.gamma * (1 - batch["terminated"]) * (
                q2 - alpha * logp2.unsqueeze(-1)
            )

    def one_update(self) -> None:
        timers = self.timers
        with timers("replay"):
            batch = self.sample()
        actor_step = self.count % self.interval == 0
        with timers("loss_forward"):
            alpha = self.log_alpha.detach().exp()
            y = self.target(batch, alpha)
            o = batch["obs"]
            x = torch.cat([o, batch["action"]], -1)
            total = sum(0.5 * (c(x) - y).pow(2).mean() for c in self.critics)
            if actor_step:
                a_pi, logp = self.policy(o)
                x_pi = torch.cat([o, a_pi], -1)
                q_pi = torch.stack([forward_detached(c, x_pi) for c in self.critics]).min(0).values
                total = total + (alpha * logp - q_pi.squeeze(-1)).mean()
                if not self.fixed_alpha:
                    total = total - (self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        with timers("backward"):
            total.backward()
        with timers("optimiser"):
            clip_and_step(self.critic_opt, self.critic_params, self.clip)
            if actor_step:
                clip_and_step(self.actor_opt, list(self.policy.parameters()), self.clip)
                if not self.fixed_alpha:
                    clip_and_step(self.alpha_opt, [self.log_alpha], self.clip)
            for opt in (self.critic_opt, self.actor_opt, self.alpha_opt):
                opt.zero_grad(set_to_none=True)
        with timers("target_update"):
            soft_update(self.target_params, self.critic_params, self.tau)


def main(argv=None) -> None:
    args = parse_args("raw-PyTorch SAC floor", argv)
    task, _, algo = setup(args)
    report(run_loop(args, task, SACFloor(task, algo, args.capacity, args.seed)))


if __name__ == "__main__":
    main()
