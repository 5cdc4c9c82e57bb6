"""The bucket-loading env's contract: specs, seeding, resets, phases, reward, rendering, config."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml
from torchrl.envs.utils import check_env_specs, step_mdp

from drlr import DrlrError
from drlr.envs.bucket_loading import BucketLoadingEnv, make_bucket_loading_env
from drlr.envs.bucket_reward import DENSE_SCALE, fill_reward_from_torque, sparse_reward
from drlr.envs.factory import make_env

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "env" / "bucket_loading.yaml"


@pytest.mark.parametrize("num_envs", [1, 1024])
def test_check_env_specs(num_envs):
    env = make_bucket_loading_env(num_envs=num_envs, seed=0)
    check_env_specs(env)
    assert env.observation_spec["observation"].shape == (num_envs, 5)  # paper's 4 + t / horizon
    assert env.action_spec.shape == (num_envs, 3)
    assert env.action_spec.space.low.min() == -1 and env.action_spec.space.high.max() == 1
    assert env.reward_spec.shape == (num_envs, 1)
    assert BucketLoadingEnv.task_metrics == ("fill_rate", "end_pose_error")


def test_factory_builds_the_yaml_config_and_specs_pass():
    cfg = yaml.safe_load(CONFIG.read_text())
    assert cfg["name"] == "bucket_loading" and cfg["max_episode_steps"] is None
    assert cfg["reward"] == "sparse" and cfg["task_defaults"] == {
        "replay_capacity": 200000,
        "alpha_init": 0.01,
        "fixed_alpha": True,
        "ref": {"input_noise": 0.1},
    }
    env = make_env(cfg, num_envs=2, seed=0)
    check_env_specs(env)


def test_bad_options_raise_one_line_errors():
    with pytest.raises(DrlrError, match="unknown option 'slope'"):
        make_bucket_loading_env(slope=30)
    with pytest.raises(DrlrError, match="setting='gravel'"):
        make_bucket_loading_env(setting="gravel")
    with pytest.raises(DrlrError, match="reward_window"):
        make_bucket_loading_env(horizon=10, reward_window=20)


def _random_rollout(seed: int, steps: int = 40) -> torch.Tensor:
    env = make_bucket_loading_env(num_envs=8, seed=seed)
    gen = torch.Generator().manual_seed(123)
    td = env.reset()
    out = []
    for _ in range(steps):
        td["action"] = torch.rand(8, 3, generator=gen) * 2 - 1
        td = env.step(td)
        out.append(td["next", "observation"])
        td = step_mdp(td)
    return torch.stack(out)


def test_same_seed_same_episodes_and_different_seed_differs():
    a, b, c = _random_rollout(3), _random_rollout(3), _random_rollout(4)
    assert torch.equal(a, b)
    assert (a - c).abs().max() > 0.05


def test_partial_reset_only_touches_the_masked_envs():
    env = make_bucket_loading_env(num_envs=2, seed=0, obs_noise=0.0)
    td = env.reset()
    for _ in range(10):
        td = step_mdp(env.step(td.set("action", torch.tensor([[-1.0, 0.25, 0.0]] * 2))))
    before = td["observation"].clone()
    assert (before[:, 2] > 0.4).all()  # both loaders advanced
    out = env.reset(td.set("_reset", torch.tensor([[True], [False]])))
    assert out["observation"][0, 2] == 0.0 and torch.equal(out["observation"][1], before[1])


def test_episode_terminates_at_the_horizon_and_observes_its_progress():
    env = make_bucket_loading_env(num_envs=3, seed=0, horizon=30, reward_window=10)
    roll = env.rollout(100, break_when_any_done=True)
    assert roll.shape == (3, 30)
    nxt = roll["next"]
    assert nxt["terminated"][:, -1].all() and not nxt["terminated"][:, :-1].any()
    assert not nxt["truncated"].any() and torch.equal(nxt["done"], nxt["terminated"])
    torch.testing.assert_close(roll["observation"][0, :, 4], torch.arange(30) / 30.0)
    assert nxt["observation"][:, -1, 4].eq(1.0).all()


def test_truncated_end_and_the_papers_four_entries_as_options():
    env = make_bucket_loading_env(
        num_envs=2,
        seed=0,
        horizon=30,
        reward_window=10,
        episode_end="truncated",
        observe_time=False,
    )
    check_env_specs(env)
    nxt = env.rollout(100, break_when_any_done=True)["next"]
    assert nxt["observation"].shape == (2, 30, 4)
    assert nxt["truncated"][:, -1].all() and not nxt["terminated"].any()
    with pytest.raises(DrlrError, match="episode_end"):
        make_bucket_loading_env(episode_end="never")
    with pytest.raises(DrlrError, match="fail_cost"):
        make_bucket_loading_env(fail_cost=-1.0)


def test_phase_switch_latches_and_stops_the_loader():
    env = make_bucket_loading_env(num_envs=1, seed=0, obs_noise=0.0)
    td = env.reset()
    dig, curl, dump = [[-1.0, 0.25, 0.0]], [[-1.0, -0.6, 0.0]], [[-1.0, 0.9, 0.0]]
    for a in [dig] * 5 + [curl] + [dump] * 5:
        td = step_mdp(env.step(td.set("action", torch.tensor(a))))
        if a is curl:
            stop_at = td["observation"][0, 2].item()
    assert td["phase"].item()  # latched although q_d2 went back above -0.5
    assert td["observation"][0, 2].item() == pytest.approx(stop_at, abs=1e-3)
    assert stop_at > 0.2  # it had advanced in P1


def test_sparse_reward_formula():
    t = torch.tensor([[99], [100], [101], [150], [150], [150]])
    r_f = torch.tensor([[0.9], [0.9], [0.9], [0.95], [0.3], [0.6]])
    r_e = torch.tensor([[0.9], [0.9], [0.9], [0.98], [0.9], [0.55]])
    r = sparse_reward(r_f, r_e, t, horizon=150, window=50)  # the paper's failure cost, 10
    # before the window, first window step, inside, success, failure (R_f < 0.5), partial
    torch.testing.assert_close(r, torch.tensor([[0.0], [0.0], [1.8], [1.93], [-10.0], [1.15]]))
    r = sparse_reward(r_f, r_e, t, horizon=150, window=50, fail_cost=50.0)
    torch.testing.assert_close(r[4], torch.tensor([-50.0]))


def test_fill_reward_reads_the_payload_torque():
    env = make_bucket_loading_env(num_envs=1, seed=0)
    env.reset()
    q = torch.tensor([[0.6, -1.0]])
    mass = env.density * 0.8 * env.params.capacity
    tau = env.model.payload_torque((torch.sin(q), torch.cos(q)), mass)
    r_f = fill_reward_from_torque(-tau[:, :1], env.density, q[:, :1], env.params.boom_length, 3.5)
    assert r_f.item() == pytest.approx(0.8, rel=1e-5)


def _final_state(env: BucketLoadingEnv, fill: float, frac_to_end: float) -> torch.Tensor:
    """Put every env one step before the horizon at a hand-built pose and bucket load."""
    q = env.q_end + frac_to_end * (env.q_init - env.q_end)
    env.q, env.q_ref, env.qd = q.clone(), q.clone(), torch.zeros_like(q)
    env.volume = torch.full_like(env.volume, fill * env.params.capacity)
    env.tau_hat = env.model.payload_torque((torch.sin(q), torch.cos(q)), env.density * env.volume)
    env.phase[:] = True
    env.t[:] = env.horizon - 1
    return 2 * (q - env.act_lo) / env.act_span - 1  # the action holding that pose


@pytest.mark.parametrize(
    "fill, frac, expected_reward, expected_success",
    [
        (0.95, 0.0, 1.95, True),
        (0.3, 0.0, -50.0, False),  # failure cost: reward_window (50) by default
        (0.6, 0.4, 1.2, True),
        (0.8, 0.6, -50.0, False),
    ],
)
def test_reward_on_hand_built_final_states(fill, frac, expected_reward, expected_success):
    env = make_bucket_loading_env(num_envs=4, seed=1, obs_noise=0.0)
    td = env.reset()
    hold = _final_state(env, fill, frac)
    td = env.step(td.set("action", torch.cat([hold, torch.zeros(4, 1)], -1)))["next"]
    torch.testing.assert_close(td["reward"], torch.full((4, 1), expected_reward), atol=0.02, rtol=0)
    assert (td["success"] == expected_success).all() and td["done"].all()
    torch.testing.assert_close(td["fill_rate"], torch.full((4, 1), fill), atol=1e-4, rtol=0)


def test_dense_reward_adds_the_potential_difference():
    returns = {}
    for reward in ("sparse", "dense"):
        env = make_bucket_loading_env(
            num_envs=4, seed=2, reward=reward, horizon=40, reward_window=10
        )
        torch.manual_seed(0)
        roll = env.rollout(40, break_when_any_done=False)
        returns[reward] = roll["next", "reward"].sum(1)
        last = roll["next"][:, -1]
    potential = last["fill_rate"] + 1 - last["end_pose_error"] / env.d_max
    torch.testing.assert_close(
        returns["dense"] - returns["sparse"], DENSE_SCALE * potential, atol=1e-3, rtol=0
    )


def test_fill_stays_within_capacity_under_random_and_deep_digging():
    env = make_bucket_loading_env(num_envs=128, seed=5)
    fills = env.rollout(150, break_when_any_done=False)["next", "fill_rate"]
    dig = make_bucket_loading_env(num_envs=64, seed=6, setting="sand")
    td, deep = dig.reset(), []
    for _ in range(60):  # boom down, bucket level: the loader ploughs into the pile
        td = step_mdp(dig.step(td.set("action", torch.tensor([[-1.0, 0.25, 0.0]] * 64))))
        deep.append(td["fill_rate"])
    deep = torch.stack(deep)
    assert fills.max() <= 1.0 and fills.min() >= 0.0
    assert deep.max() == 1.0 and deep.min() >= 0.0  # capacity reached, never exceeded


def test_render_draws_the_scene_and_the_load():
    env = make_bucket_loading_env(num_envs=2, seed=0)
    env.reset()
    empty = env.render(0)
    assert empty.shape == (240, 400, 3) and empty.dtype.name == "uint8"
    env.volume[1] = env.params.capacity
    full = env.render(1)
    material = torch.tensor([150, 110, 60], dtype=torch.uint8)
    count = lambda img: (torch.from_numpy(img) == material).all(-1).sum().item()  # noqa: E731
    assert count(empty) == 0 and count(full) > 200
    assert len({tuple(c) for c in empty.reshape(-1, 3).tolist()}) >= 6  # sky, ground, pile, arm...
