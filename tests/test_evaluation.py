"""Evaluation episodes: metrics from the env's entries, success on termination, video files."""

import imageio.v2 as imageio
import pytest
import torch
from tensordict.nn import TensorDictModule
from torch import nn

from drlr.envs import make_env
from drlr.run.evaluation import evaluate


class PushAlongVelocity(nn.Module):
    """A MountainCar controller that reaches the flag (energy pumping)."""

    def forward(self, obs):
        return torch.where(obs[..., 1:2] >= 0, 1.0, -1.0)


def test_success_rate_and_episode_length_on_mountain_car():
    env = make_env({"name": "MountainCarContinuous-v0", "max_episode_steps": 999}, seed=0)
    pumping = TensorDictModule(PushAlongVelocity(), in_keys=["observation"], out_keys=["action"])
    metrics, rollouts = evaluate(pumping, env, 2, success_on_termination=True)
    assert metrics["success"] == 1.0 and metrics["episode_length"] < 300
    assert metrics["return"] == pytest.approx(
        sum(float(r["next", "reward"].sum()) for r in rollouts) / 2, rel=1e-5
    )
    idle = TensorDictModule(
        lambda o: torch.zeros(*o.shape[:-1], 1), in_keys=["observation"], out_keys=["action"]
    )
    metrics, _ = evaluate(idle, env, 1, success_on_termination=True)
    assert metrics["success"] == 0.0 and metrics["episode_length"] == 999


def test_video_of_the_first_episode(tmp_path):
    env = make_env({"name": "Pendulum-v1", "max_episode_steps": 15}, seed=0, render=True)
    zero = TensorDictModule(
        lambda o: torch.zeros(*o.shape[:-1], 1), in_keys=["observation"], out_keys=["action"]
    )
    evaluate(zero, env, 2, video_path=tmp_path / "v.mp4")
    frames = imageio.mimread(tmp_path / "v.mp4")
    assert len(frames) == 16 and frames[0].ndim == 3  # reset frame + 15 steps


def test_every_policy_starts_from_the_same_states_and_lines_per_policy():
    from drlr.run.evaluation import evaluate_policies, format_evaluations

    env = make_env({"name": "Pendulum-v1", "max_episode_steps": 5}, seed=0)

    def const(value):
        return TensorDictModule(
            lambda o: torch.full((*o.shape[:-1], 1), value),
            in_keys=["observation"],
            out_keys=["action"],
        )

    results = evaluate_policies({"rl": const(0.0), "hybrid": const(2.0)}, env, 2, seed=7)
    (rl, rl_rollouts), (hy, hy_rollouts) = results["rl"], results["hybrid"]
    for a, b in zip(rl_rollouts, hy_rollouts, strict=True):
        assert torch.equal(a["observation"][0], b["observation"][0])  # same initial states
    assert not torch.equal(rl_rollouts[0]["observation"][-1], hy_rollouts[0]["observation"][-1])
    assert not torch.equal(rl_rollouts[0]["observation"][0], rl_rollouts[1]["observation"][0])
    logged = {f"eval/{n}/{k}": v for n, (m, _) in results.items() for k, v in m.items()}
    lines = format_evaluations(logged)
    assert [line.split(":")[0] for line in lines] == ["rl", "hybrid"]
    assert f"return={rl['return']:.4g}" in lines[0] and f"return={hy['return']:.4g}" in lines[1]


def test_train_and_eval_count_success_at_the_episode_end_alike():
    """Success reached and lost again within an episode is a failure in both counts."""
    from tensordict import TensorDict

    from drlr.run.evaluation import _episode_metrics
    from drlr.run.hooks import ended_success

    def episode(flags):
        n = len(flags)
        done = torch.zeros(n, 1, dtype=torch.bool)
        done[-1] = True
        nxt = {
            "reward": torch.zeros(n, 1),
            "success": torch.tensor(flags).reshape(n, 1),
            "done": done,
            "terminated": torch.zeros(n, 1, dtype=torch.bool),
        }
        return TensorDict({"next": nxt}, [n])

    for flags, want in (([0, 1, 1, 0], 0.0), ([0, 0, 1, 1], 1.0), ([1, 0, 0, 1], 1.0)):
        ep = episode([bool(f) for f in flags])
        assert _episode_metrics(ep, object(), False)["success"] == want
        train = ended_success(ep, ep["next", "done"].reshape(-1), False)
        assert train.float().tolist() == [want]
