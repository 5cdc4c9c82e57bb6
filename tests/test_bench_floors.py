"""The raw-PyTorch floors of ``drlr bench`` (:mod:`drlr.bench.floors`): DRLR's bootstrap and acting
by hand on fixed tiny networks, the ensemble reference, and each floor program end to end.

Fixed networks: target critics Q'_1 = s0 + a and Q'_2 = s1 - a + 0.5 (Q' = their min), a stub
policy with fixed actions and log-probs, and (for acting) a constant reference mu(s) = 0.25.
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from pendulum_demos import write_pendulum_demos
from torch import nn

from drlr.bench.floors import drlr as floor_drlr
from drlr.bench.floors import td3 as floor_td3
from drlr.bench.floors.drlr import DRLRFloor, ReferenceMLP
from drlr.bench.result import RESULT_PREFIX
from drlr.config import compose, plain

GAMMA, ALPHA = 0.9, 0.5
TASK = SimpleNamespace(
    obs_dim=2, act_dim=1, low=-np.ones(1, np.float32), high=np.ones(1, np.float32)
)
ALGO = {
    "batch_size": 2,
    "demo_batch_size": 1,
    "compare_batch_size": 1,
    "utd": 1,
    "gamma": GAMMA,
    "tau": 0.005,
    "grad_clip": 1.0,
    "actor_lr": 3e-4,
    "critic_lr": 3e-4,
    "alpha_lr": 3e-4,
    "alpha_init": ALPHA,
    "fixed_alpha": True,
    "num_qvalue_nets": 2,
    "num_min": 2,
    "actor_net": {"hidden": [4]},
    "critic_net": {"hidden": []},  # one Linear per critic: Q(s, a) = w . [s, a] + b
}
HEADS = [([1.0, 0.0, 1.0], 0.0), ([0.0, 1.0, -1.0], 0.5)]  # (w over [s0, s1, a], b)


def q_by_hand(s, a):
    return min(w[0] * s[0] + w[1] * s[1] + w[2] * a + b for w, b in HEADS)


class FixedPolicy(nn.Module):
    """pi's sample and log-prob: fixed values, whatever the states."""

    def __init__(self, action, log_prob) -> None:
        super().__init__()
        self.action, self.log_prob = torch.tensor(action), torch.tensor(log_prob)

    def forward(self, obs, deterministic: bool = False):
        return self.action.reshape(-1, 1)[: obs.reshape(-1, 2).shape[0]], self.log_prob


class ConstMu(nn.Module):
    def forward(self, obs):
        return torch.full((*obs.shape[:-1], 1), 0.25)


def _demos(n=4):
    g = np.random.default_rng(0)
    return {
        "obs": g.normal(size=(n, 2)).astype(np.float32),
        "action": g.uniform(-1, 1, (n, 1)).astype(np.float32),
        "reward": np.zeros((n, 1), np.float32),
        "next_obs": g.normal(size=(n, 2)).astype(np.float32),
        "terminated": np.zeros((n, 1), np.float32),
    }


def _floor(round_frames=200) -> DRLRFloor:
    torch.manual_seed(0)
    ref_cfg = {"ensemble": 1, "net": {"hidden": [4]}}
    floor = DRLRFloor(TASK, ALGO, 100, 0, _demos(), ref_cfg, round_frames)
    for net, (w, b) in zip(floor.targets, HEADS, strict=True):
        with torch.no_grad():
            net[0].weight.copy_(torch.tensor([w]))
            net[0].bias.fill_(b)
    return floor


def _batch(demo_state):
    """Two online rows (the second terminated) and one demo row at ``demo_state``."""
    return {
        "next_obs": torch.tensor([[0.0, 0.0], [1.0, 0.5]]),
        "next_mu": torch.tensor([[0.25], [0.25]]),
        "reward": torch.tensor([[1.0], [0.0]]),
        "terminated": torch.tensor([[0.0], [1.0]]),
        "demo_next_obs": torch.tensor([demo_state]),
        "demo_next_mu": torch.tensor([[0.25]]),
    }


A_RL, LOGP = [0.5, 0.0], [-1.0, 2.0]


@pytest.mark.parametrize(
    "demo_state, mu_wins",
    [
        ([2.0, 2.0], True),  # Q'(s'_j, mu) = min(2.25, 2.25) = 2.25 > mean(0, 1) = 0.5
        ([-1.0, -1.0], False),  # Q'(s'_j, mu) = min(-0.75, -0.75) = -0.75 < 0.5
    ],
)
def test_floor_drlr_bootstraps_with_mu_exactly_when_the_demo_mean_wins(demo_state, mu_wins):
    floor = _floor()
    floor.policy = FixedPolicy(A_RL, LOGP)
    batch = _batch(demo_state)
    q_rl = [q_by_hand(s, a) for s, a in zip(batch["next_obs"].tolist(), A_RL, strict=True)]
    assert q_rl == [0.0, 1.0]
    assert (q_by_hand(demo_state, 0.25) > sum(q_rl) / 2) is mu_wins

    a_star, q_next, use_ref = floor.bootstrap(batch, torch.tensor([A_RL]).T)
    assert use_ref is mu_wins
    expected_action = [0.25, 0.25] if mu_wins else A_RL
    assert a_star.reshape(-1).tolist() == expected_action
    by_hand = [
        q_by_hand(s, a) for s, a in zip(batch["next_obs"].tolist(), expected_action, strict=True)
    ]
    assert by_hand == ([0.25, 0.75] if mu_wins else [0.0, 1.0])
    assert q_next.reshape(-1).tolist() == pytest.approx(by_hand)

    # the target keeps the RL sample's log-prob whichever action bootstraps; row 2 is terminated
    y = floor.target(batch, torch.tensor(ALPHA)).reshape(-1)
    y0 = 1.0 + GAMMA * (by_hand[0] - ALPHA * LOGP[0])
    assert y.tolist() == pytest.approx([y0, 0.0])
    assert y0 == pytest.approx(1.675 if mu_wins else 1.45)


def test_floor_drlr_acts_with_mu_when_the_demo_value_beats_pi():
    floor = _floor(round_frames=2)
    floor.policy, floor.mu = FixedPolicy([0.5], [0.0]), ConstMu()
    # demo states (2, 2): demo value min(2.25, 2.25) = 2.25; at s = (0, 0) Q'(s, pi) = min(0.5, 0) = 0
    floor.demo_states = torch.tensor([[2.0, 2.0]])
    assert floor.act(np.zeros(2, np.float32)).tolist() == [0.25]
    assert float(floor.demo_value) == pytest.approx(2.25)
    # refreshed once per round (2 frames): a demo value of -0.75 loses to Q'(s, pi) = 0
    floor.demo_states = torch.tensor([[-1.0, -1.0]])
    assert floor.act(np.zeros(2, np.float32)).tolist() == [0.25]  # same round, same value
    assert floor.act(np.zeros(2, np.float32)).tolist() == [0.5]
    assert float(floor.demo_value) == pytest.approx(-0.75)


def test_floor_drlr_stores_mu_of_every_next_state_and_prefills_the_demos():
    floor = _floor()
    demos = _demos()
    assert floor.buffer.size == len(demos["obs"])  # prefill_replay: all
    with torch.no_grad():
        mu = floor.mu(torch.as_tensor(demos["next_obs"])).numpy()
    np.testing.assert_allclose(floor.buffer.columns["next_mu"][:4], mu, rtol=1e-6)
    np.testing.assert_allclose(floor.demo_buffer.columns["next_mu"], mu, rtol=1e-6)
    nxt = np.array([0.3, -0.2], np.float32)
    floor.store(np.zeros(2, np.float32), np.zeros(1, np.float32), 1.0, nxt, False)
    with torch.no_grad():
        expected = floor.mu(torch.from_numpy(nxt).unsqueeze(0))[0].numpy()
    np.testing.assert_allclose(floor.buffer.columns["next_mu"][4], expected, rtol=1e-6)
    before = [p.clone() for p in floor.critic_params]
    floor.update()
    assert all(not torch.equal(a, b) for a, b in zip(before, floor.critic_params, strict=True))


def test_ensemble_reference_is_the_mean_of_its_members():
    torch.manual_seed(0)
    low, high = -2 * np.ones(2, np.float32), np.ones(2, np.float32)
    mu = ReferenceMLP(3, 2, [5, 4], 3, low, high)
    states = torch.randn(10, 3)
    mu.fit(states)
    x = torch.randn(6, 3)
    members = []
    for k in range(3):
        h = (x - mu.mean) / mu.std
        for i, (w, b) in enumerate(zip(mu.net.weights, mu.net.biases, strict=True)):
            h = h @ w[k] + b[k]
            h = torch.relu(h) if i < 2 else h
        members.append(-0.5 + 1.5 * torch.tanh(h))
    torch.testing.assert_close(mu(x), torch.stack(members).mean(0))


def _run_floor(module, capsys, extra=(), algo="sac"):
    algo_cfg = plain(compose([f"algo={algo}"]).algo)
    algo_cfg.update(alpha_init=0.1, fixed_alpha=False)
    for net in ("actor_net", "critic_net"):
        algo_cfg[net] = {**algo_cfg[net], "hidden": [8]}
    args = ["--env-json", json.dumps({"name": "Pendulum-v1", "max_episode_steps": 20})]
    args += ["--algo-json", json.dumps(algo_cfg), "--init-random", "4", "--warmup", "3"]
    args += ["--frames", "5", "--capacity", "500", *extra]
    module.main(args)
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith(RESULT_PREFIX)
    return json.loads(line[len(RESULT_PREFIX) :])


def test_floor_programs_print_their_result_line(tmp_path, capsys):
    demos = write_pendulum_demos(tmp_path / "demos.npz")
    ref = json.dumps({"ensemble": 3, "net": {"hidden": [8]}})
    extra = ["--demos", str(demos), "--ref-json", ref, "--round-frames", "2"]
    result = _run_floor(floor_drlr, capsys, extra, algo="drlr")
    assert result["program"] == "floor_drlr" and result["frames"] == 5
    assert 0.0 <= result["ref_selected"] <= 1.0
    assert sum(result["parts_ms"].values()) == pytest.approx(result["cpu_ms_per_step"], rel=1e-6)
    ibrl = _run_floor(floor_td3, capsys, ["--reference"], algo="ibrl")
    td3 = _run_floor(floor_td3, capsys, algo="td3")
    assert (ibrl["program"], td3["program"]) == ("floor_ibrl", "floor_td3")
    assert math.isfinite(td3["steps_per_s"])
