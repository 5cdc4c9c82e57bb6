"""Build training and evaluation environments from an ``env`` config.

Two sources of environments:

- any gymnasium id with Box observation and action spaces, through TorchRL's ``GymEnv``;
- the project's own tasks by name (``bucket_loading``, ``open_drawer``), registered in
  :data:`PROJECT_ENVS` as ``"module:callable"`` strings so that nothing is imported before it is used.

Every env gets the same transforms: float32 observations, a step counter (time-limit truncation),
the running episode return and an init tracker. A project env factory is called as
``factory(num_envs=N, seed=S, device=D, **task_kwargs)`` and returns a TorchRL ``EnvBase`` whose
observation is the flat ``"observation"`` entry and whose action lies in a ``Bounded`` box.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

from torchrl.envs import (
    Compose,
    DoubleToFloat,
    EnvBase,
    GymEnv,
    InitTracker,
    RewardSum,
    SerialEnv,
    StepCounter,
    TransformedEnv,
)

from drlr import DrlrError

PROJECT_ENVS: dict[str, str] = {
    "bucket_loading": "drlr.envs.bucket_loading:make_bucket_loading_env",
    "open_drawer": "drlr.envs.open_drawer:make_open_drawer_env",
}

# Scripted experts of the project tasks: ``cls(env, noise=..., seed=..., **kw)`` is a TensorDict
# module that reads the env's output tensordict and writes ``"action"``.
PROJECT_EXPERTS: dict[str, str] = {
    "bucket_loading": "drlr.envs.bucket_loading_expert:BucketLoadingExpert",
    "open_drawer": "drlr.envs.open_drawer_expert:OpenDrawerExpert",
    "MountainCarContinuous-v0": "drlr.envs.mountain_car_expert:MountainCarExpert",
}

# Keys of the env config that the factory itself consumes; every other key goes to the task.
_FACTORY_KEYS = {
    "name",
    "max_episode_steps",
    "num_envs",
    "success_on_termination",
    "task_metrics",
    "task_defaults",
}


def resolve(target: str) -> Callable[..., Any]:
    """Import ``"module:attr"`` and return the attribute."""
    module_name, attr = target.split(":")
    return getattr(importlib.import_module(module_name), attr)


def _gym_env(name: str, num_envs: int, device: str, render: bool = False) -> EnvBase:
    import gymnasium as gym

    if name not in gym.registry:
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)  # spawned collector workers need the registration too
    if name not in gym.registry:
        raise DrlrError(
            f"unknown environment {name!r}: use a gymnasium id (e.g. Pendulum-v1) or one of "
            f"{sorted(PROJECT_ENVS)}"
        )
    if num_envs > 1:
        return SerialEnv(num_envs, _GymFactory(name, device))
    if render:
        return GymEnv(name, device=device, render_mode="rgb_array")
    return GymEnv(name, device=device)


class _GymFactory:
    """Picklable zero-argument factory (collector workers are spawned, closures do not pickle)."""

    def __init__(self, name: str, device: str) -> None:
        self.name, self.device = name, device

    def __call__(self) -> EnvBase:
        return GymEnv(self.name, device=self.device)


def make_base_env(
    env_cfg: Mapping[str, Any],
    num_envs: int = 1,
    device: str = "cpu",
    seed: int = 0,
    render: bool = False,
) -> EnvBase:
    """The task without drlr's standard transforms (seeded); ``render`` enables rgb frames."""
    name = env_cfg["name"]
    if name in PROJECT_ENVS:
        task_kwargs = {k: v for k, v in env_cfg.items() if k not in _FACTORY_KEYS}
        env = resolve(PROJECT_ENVS[name])(
            num_envs=num_envs, seed=seed, device=device, **task_kwargs
        )
    else:
        env = _gym_env(name, num_envs, device, render)
        env.set_seed(seed)
    return env


def make_env(
    env_cfg: Mapping[str, Any],
    num_envs: int = 1,
    device: str = "cpu",
    seed: int = 0,
    render: bool = False,
) -> TransformedEnv:
    """The task with float32 observations, step counter, episode return and init tracker."""
    base = make_base_env(env_cfg, num_envs=num_envs, device=device, seed=seed, render=render)
    max_steps = env_cfg.get("max_episode_steps")
    return TransformedEnv(
        base,
        Compose(DoubleToFloat(), StepCounter(max_steps=max_steps), RewardSum(), InitTracker()),
    )


class EnvFactory:
    """Picklable ``make_env`` with bound arguments, for collector workers and evaluation."""

    def __init__(
        self, env_cfg: Mapping[str, Any], num_envs: int = 1, device: str = "cpu", seed: int = 0
    ):
        self.env_cfg = dict(env_cfg)
        self.num_envs, self.device, self.seed = num_envs, device, seed

    def __call__(self) -> TransformedEnv:
        return make_env(self.env_cfg, num_envs=self.num_envs, device=self.device, seed=self.seed)
