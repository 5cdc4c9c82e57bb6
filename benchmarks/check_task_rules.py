"""Check that the project tasks' episode rules make success the return's optimum.

Prints, for each task, the returns of scripted behaviours and the margins between neighbours of
the order the task implies (docs/envs/open_drawer.md "Episode rule", docs/envs/bucket_loading.md
"Episode rule and failure cost"), under the default rule and under the original's:

- open drawer, dense and sparse: open fully > open 0.3 m and hold > hover at the handle > stay away;
- bucket loading, sand and stone: expert > half fill > empty lift > idle;
- bucket loading, Q-return bias: a critic fitted by TD evaluation of the (noisy) expert on expert
  episodes, Q(s_t, a_t) - G_t on held-out expert episodes (G_t the discounted Monte-Carlo return),
  at the last steps, for the paper's rule (truncated, 4 entries), terminated alone, and the default
  (terminated, t / horizon observed).

    MUJOCO_GL=egl python benchmarks/check_task_rules.py [--drawer-episodes 2] [--bucket-episodes 200]
        [--fqe-steps 20000] [--skip-drawer] [--skip-bucket] [--skip-bias]

About 2.5 minutes of CPU time on one core (7 minutes of wall time on the shared 2-core
development machine); the Q-return bias is most of it.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import torch  # noqa: E402
from torch import nn  # noqa: E402

from drlr.envs.bucket_loading import BucketLoadingEnv  # noqa: E402
from drlr.envs.bucket_loading_expert import BucketLoadingExpert  # noqa: E402

GAMMA = 0.99  # the paper's discount (configs/algo/*.yaml)
BUCKET_RULES = {  # name: task options
    "paper (truncated, 4 obs, fail 10)": {
        "episode_end": "truncated",
        "observe_time": False,
        "fail_cost": 10.0,
    },
    "terminated, 4 obs, fail 50": {"episode_end": "terminated", "observe_time": False},
    "default (terminated, t/T obs, fail 50)": {},
}


# ----------------------------------------------------------------------------- scripted returns
def print_order(title: str, out: dict[str, dict[str, float]], names: tuple[str, ...]) -> None:
    """One row per behaviour (return, discounted return, extras) and the margins of the order."""
    print(f"\n{title}")
    for name in names:
        row = "  ".join(f"{k}={v:.4g}" for k, v in out[name].items())
        print(f"  {name:12s} {row}")
    returns = [out[n]["return"] for n in names]
    margins = [
        f"{a} - {b}: {out[a]['return'] - out[b]['return']:+.1f}"
        for a, b in zip(names, names[1:], strict=False)
    ]
    ok = all(x > y for x, y in zip(returns, returns[1:], strict=False))
    print(f"  margins: {'; '.join(margins)}  -> order {'holds' if ok else 'VIOLATED'}")


def check_drawer(episodes: int) -> None:
    from drlr.envs.open_drawer_policies import POLICY_NAMES, scripted_returns

    names = POLICY_NAMES[:2] + ("open_0.38",) + POLICY_NAMES[2:]
    for rule in ("absorbing", "terminate"):
        for reward in ("dense", "sparse"):
            t0 = time.perf_counter()
            out = scripted_returns(
                reward, rule, episodes=episodes, seed=0, names=names, gamma=GAMMA
            )
            title = (
                f"open drawer, reward={reward}, success_rule={rule} ({episodes} episodes, seed 0, "
                f"{time.perf_counter() - t0:.0f} s)"
            )
            print_order(title, out, POLICY_NAMES)
            print(f"  (open_0.38, just short of success: return {out['open_0.38']['return']:.1f})")


def check_bucket(episodes: int) -> None:
    from drlr.envs.bucket_policies import POLICY_NAMES, scripted_returns

    names = POLICY_NAMES[:2] + ("fill_0.4",) + POLICY_NAMES[2:]
    for rule, kwargs in (("default", {}), ("paper's fail cost 10", {"fail_cost": 10.0})):
        for setting in ("sand", "stone"):
            out = scripted_returns(
                setting, episodes=episodes, seed=0, gamma=GAMMA, names=names, **kwargs
            )
            print_order(
                f"bucket loading, {setting}, {rule} ({episodes} episodes, seed 0)",
                out,
                POLICY_NAMES,
            )
            print(f"  (fill_0.4, a failed partial fill: return {out['fill_0.4']['return']:.1f})")


# ----------------------------------------------------------------------------- Q-return bias
def expert_episodes(task_kwargs: dict, episodes: int, seed: int, noise: float = 0.1) -> dict:
    """Transitions of noisy-expert episodes (train setting), with the behaviour's next action."""
    env = BucketLoadingEnv(num_envs=episodes, seed=seed, **task_kwargs)
    expert = BucketLoadingExpert(noise=noise, seed=seed)
    with torch.no_grad():
        roll = env.rollout(env.horizon, expert, break_when_any_done=False)
        final_action = expert(roll["next"][:, -1].clone())["action"]  # a_T at s_T (bootstrap)
    nxt = roll["next"]
    next_action = torch.cat([roll["action"][:, 1:], final_action[:, None]], 1)
    reward = nxt["reward"].squeeze(-1)
    ret = torch.zeros_like(reward)
    acc = torch.zeros(episodes)
    for t in reversed(range(reward.shape[1])):  # the task ends at the horizon under every rule
        acc = reward[:, t] + GAMMA * acc
        ret[:, t] = acc
    return {
        "obs": roll["observation"],
        "action": roll["action"],
        "reward": reward,
        "next_obs": nxt["observation"],
        "next_action": next_action,
        "terminated": nxt["terminated"].squeeze(-1).float(),
        "mc_return": ret,
    }


class Critic(nn.Module):
    """Q(s, a): an MLP on the standardised (observation, action)."""

    def __init__(self, inputs: torch.Tensor, hidden: int = 128) -> None:
        super().__init__()
        self.register_buffer("mean", inputs.mean(0))
        self.register_buffer("std", inputs.std(0).clamp_min(1e-3))
        dim = inputs.shape[-1]
        self.net = nn.Sequential(
            nn.Linear(dim, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net((x - self.mean) / self.std).squeeze(-1)


def fit_q(data: dict, steps: int, seed: int = 0, batch: int = 256, tau: float = 0.01) -> nn.Module:
    """TD evaluation of the behaviour: Q(s, a) <- r + gamma (1 - terminated) Q'(s', a')."""
    torch.manual_seed(seed)
    flat = {k: v.reshape(-1, *v.shape[2:]) for k, v in data.items()}
    sa = torch.cat([flat["obs"], flat["action"]], -1)
    next_sa = torch.cat([flat["next_obs"], flat["next_action"]], -1)
    q, target = Critic(sa), Critic(sa)
    target.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=1e-3)
    n = sa.shape[0]
    for _ in range(steps):
        i = torch.randint(n, (batch,))
        with torch.no_grad():
            y = flat["reward"][i] + GAMMA * (1.0 - flat["terminated"][i]) * target(next_sa[i])
        loss = (q(sa[i]) - y).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        with torch.no_grad():
            for p, tp in zip(q.parameters(), target.parameters(), strict=True):
                tp.lerp_(p, tau)
    return q


def q_return_bias(task_kwargs: dict, steps: int, episodes: int = 256) -> dict[str, float]:
    """Mean Q - G on 64 held-out expert episodes: last 10 steps, last step, steps 100-109, step 0."""
    train = expert_episodes(task_kwargs, episodes, seed=0)
    test = expert_episodes(task_kwargs, 64, seed=1)
    q = fit_q(train, steps)
    with torch.no_grad():
        pred = q(torch.cat([test["obs"], test["action"]], -1))
    bias = pred - test["mc_return"]
    return {
        "bias_last10": float(bias[:, -10:].mean()),
        "bias_last": float(bias[:, -1].mean()),
        "G_last10": float(test["mc_return"][:, -10:].mean()),
        "bias_t100_109": float(bias[:, 100:110].mean()),
        "G_t100_109": float(test["mc_return"][:, 100:110].mean()),
        "bias_t0": float(bias[:, 0].mean()),
        "G_t0": float(test["mc_return"][:, 0].mean()),
    }


def check_bias(steps: int) -> None:
    print(
        f"\nbucket loading, Q-return bias of a TD-evaluated critic (256 noisy-expert episodes, noise "
        f"0.1, train setting, {steps} updates, gamma {GAMMA}; 64 held-out episodes)"
    )
    for name, kwargs in BUCKET_RULES.items():
        t0 = time.perf_counter()
        out = q_return_bias(kwargs, steps)
        row = "  ".join(f"{k}={v:+.2f}" for k, v in out.items())
        print(f"  {name:40s} {row}  ({time.perf_counter() - t0:.0f} s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drawer-episodes", type=int, default=2)
    parser.add_argument("--bucket-episodes", type=int, default=200)
    parser.add_argument("--fqe-steps", type=int, default=20000)
    parser.add_argument("--skip-drawer", action="store_true")
    parser.add_argument("--skip-bucket", action="store_true")
    parser.add_argument("--skip-bias", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if not args.skip_drawer:
        check_drawer(args.drawer_episodes)
    if not args.skip_bucket:
        check_bucket(args.bucket_episodes)
    if not args.skip_bias:
        check_bias(args.fqe_steps)


if __name__ == "__main__":
    main()
