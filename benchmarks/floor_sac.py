"""Raw-PyTorch SAC floor of ``drlr bench``: the SAC update drlr runs, with nothing around it.

Plain ``nn.Linear`` nets (``algo.actor_net`` / ``algo.critic_net`` hidden widths, ReLU), twin
critics with their own target copies, a tanh-squashed Gaussian policy, learned (or fixed)
temperature, a numpy ring buffer, one env, ``algo.utd`` gradient steps per env frame on
``algo.batch_size`` uniform rows. Per step the same maths as TorchRL's ``SACLoss`` (v2, no value
net) in drlr's ``AlgorithmStepper``:

- target ``y = r + gamma (1 - terminated) (min_k Q'_k(s', a') - alpha log pi(a'|s'))``, a' ~ pi(s');
- critic loss ``0.5 sum_k mean (Q_k(s, a) - y)^2``;
- actor loss ``mean(alpha log pi(a~|s) - min_k Q_k(s, a~))`` through detached critic weights;
- temperature loss ``-mean(log_alpha (log pi(a~|s) + target_entropy))``;
- one backward of the sum, gradient-norm clip per optimiser (``algo.grad_clip``), three Adam steps,
  a fused soft update of the target critics (``algo.tau``).

Run by ``drlr bench``; by hand::

    python benchmarks/floor_sac.py --env-json '{"name": "HalfCheetah-v5"}' \
        --algo-json "$(python -c 'import json; from drlr.config import compose; from drlr.config import plain; print(json.dumps(plain(compose(["algo=sac"]).algo)))')"

prints ``BENCH_RESULT {json}`` (env steps/s, CPU ms per step, per-part ms per step).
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

LOG2 = math.log(2.0)
SCALE_BIAS = math.log(math.e - 1.0)  # TorchRL's biased softplus: softplus(0 + bias) = 1


def mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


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


def main() -> None:
    args = parse_args("raw-PyTorch SAC floor")
    task, _, algo = setup(args)
    obs_dim, act_dim = task.obs_dim, task.act_dim
    actor_hidden = list(algo["actor_net"]["hidden"])
    critic_hidden = list(algo["critic_net"]["hidden"])
    policy = Policy(obs_dim, act_dim, actor_hidden, task.low, task.high)
    n_q = int(algo.get("num_qvalue_nets", 2))
    critics = [mlp([obs_dim + act_dim, *critic_hidden, 1]) for _ in range(n_q)]
    targets = [mlp([obs_dim + act_dim, *critic_hidden, 1]) for _ in range(n_q)]
    for t, c in zip(targets, critics, strict=True):
        t.load_state_dict(c.state_dict())
        t.requires_grad_(False)
    critic_params = [p for c in critics for p in c.parameters()]
    target_params = [p for t in targets for p in t.parameters()]
    log_alpha = torch.tensor(math.log(float(algo["alpha_init"])), requires_grad=True)
    fixed_alpha = bool(algo["fixed_alpha"])
    te = algo.get("target_entropy", "auto")
    target_entropy = -act_dim / 2 if te == "half" else -act_dim if te == "auto" else float(te)
    critic_opt = torch.optim.Adam(critic_params, lr=algo["critic_lr"], fused=True)
    actor_opt = torch.optim.Adam(policy.parameters(), lr=algo["actor_lr"], fused=True)
    alpha_opt = torch.optim.Adam([log_alpha], lr=algo["alpha_lr"], fused=True)
    gamma, tau, clip = float(algo["gamma"]), float(algo["tau"]), algo.get("grad_clip")
    batch_size, utd = int(algo["batch_size"]), max(1, round(float(algo["utd"])))
    interval = int(algo.get("actor_update_interval", 1))
    buffer = RingBuffer(args.capacity, obs_dim, act_dim, args.seed)
    timers = PartTimers()
    count = [0]

    def act(obs):
        with torch.no_grad():
            action, _ = policy(torch.from_numpy(obs))
        return action.numpy()

    def one_update() -> None:
        with timers("replay"):
            o, a, r, o2, term = buffer.sample(batch_size)
        actor_step = count[0] % interval == 0
        with timers("loss_forward"):
            alpha = log_alpha.detach().exp()
            with torch.no_grad():
                a2, logp2 = policy(o2)
                x2 = torch.cat([o2, a2], -1)
                q2 = torch.stack([t(x2) for t in targets]).min(0).values
                y = r + gamma * (1 - term) * (q2 - alpha * logp2.unsqueeze(-1))
            x = torch.cat([o, a], -1)
            total = sum(0.5 * (c(x) - y).pow(2).mean() for c in critics)
            if actor_step:
                a_pi, logp = policy(o)
                x_pi = torch.cat([o, a_pi], -1)
                q_pi = torch.stack([forward_detached(c, x_pi) for c in critics]).min(0).values
                total = total + (alpha * logp - q_pi.squeeze(-1)).mean()
                if not fixed_alpha:
                    total = total - (log_alpha * (logp.detach() + target_entropy)).mean()
        with timers("backward"):
            total.backward()
        with timers("optimiser"):
            clip_and_step(critic_opt, critic_params, clip)
            if actor_step:
                clip_and_step(actor_opt, list(policy.parameters()), clip)
                if not fixed_alpha:
                    clip_and_step(alpha_opt, [log_alpha], clip)
            for opt in (critic_opt, actor_opt, alpha_opt):
                opt.zero_grad(set_to_none=True)
        with timers("target_update"):
            soft_update(target_params, critic_params, tau)
        count[0] += 1

    def update() -> None:
        for _ in range(utd):
            one_update()

    report(run_loop(args, task, buffer, act, update, timers, "floor_sac"))


if __name__ == "__main__":
    main()
