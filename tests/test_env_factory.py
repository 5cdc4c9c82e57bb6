"""Environments from config: gymnasium ids, transforms, batching, seeds, errors."""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from drlr import DrlrError
from drlr.envs import make_env

PENDULUM = {"name": "Pendulum-v1", "max_episode_steps": 10}


def test_gym_env_has_float32_obs_and_standard_transforms():
    env = make_env(PENDULUM)
    check_env_specs(env)
    td = env.rollout(12, break_when_any_done=False)
    assert td["observation"].dtype == torch.float32
    assert td["next", "step_count"].max() == 10
    assert td["next", "truncated"].reshape(-1).tolist()[9] is True  # time limit -> truncated
    assert not td["next", "terminated"].any()
    assert td["next", "episode_reward"][9].item() == pytest.approx(
        td["next", "reward"][:10].sum().item(), rel=1e-5
    )
    assert td["is_init"][0].item() and td["is_init"][10].item()


def test_several_envs_per_worker():
    env = make_env(PENDULUM, num_envs=3)
    assert env.batch_size == (3,)
    assert env.rollout(4)["observation"].shape == (3, 4, 3)


def test_seeds_are_honoured():
    a = make_env(PENDULUM, seed=1).reset()["observation"]
    b = make_env(PENDULUM, seed=1).reset()["observation"]
    c = make_env(PENDULUM, seed=2).reset()["observation"]
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_unknown_env_is_a_clear_error():
    with pytest.raises(DrlrError, match="unknown environment 'Nope-v0'"):
        make_env({"name": "Nope-v0"})
