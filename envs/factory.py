"""Build training and evaluation environments from an ``env`` config.

Three sources of environments:

- ``env=gym`` (a config with an ``id`` key): any gymnasium task, with its imports, ``gymnasium.make``
  kwargs, Dict-observation flattening and success from ``info`` (:mod:`drlr.envs.gym_task`);
- a gymnasium id as ``name`` (``env=pendulum``, ``env=mountain_car``, ``env.name=Hopper-v5`` on
  them): the same builder with the id's defaults; such a config may hold only the keys of
  :data:`_FACTORY_KEYS` (a project task's config with another ``name`` is refused);
- the project's own tasks by name (``bucket_loading``, ``open_drawer``), registered in
  :data:`PROJECT_ENVS` as ``"module:callable"`` strings so that nothing is imported before it is used.

Every env gets the same transforms: float32 observations, a step counter (time-limit truncation),
the running episode return and an init tracker; the training env may add more
(``extra_transforms``). A project env factory is called as
``factory(num_envs=N, seed=S, device=D, **task_kwargs)`` and returns a TorchRL ``EnvBase`` whose
observation is the flat ``"observation"`` entry and whose action lies in a ``Bounded`` box.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from torchrl.envs import (
    Compose,
    DoubleToFloat,
    EnvBase,
    InitTracker,
    RewardSum,
    StepCounter,
    Transform,
    TransformedEnv,
)

from drlr import DrlrError
from drlr.config.code_imports import import_modules
from drlr.envs.gym_task import check_keys, gym_layout, make_gym_env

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
    "device",
    "success_on_termination",
    "task_metrics",
    "task_defaults",
}


def resolve(target: str) -> Callable[..., Any]:
    """Import ``"module:attr"`` and return the attribute."""
    module_name, attr = target.split(":")
    return getattr(importlib.import_module(module_name), attr)


def _gym_config(env_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The ``env=gym`` config of ``env_cfg``: itself (checked), or a gymnasium id given as name."""
    if "id" in env_cfg:
        check_keys(env_cfg)
        return dict(env_cfg)
    stray = [k for k in env_cfg if k not in _FACTORY_KEYS]
    if stray:
        raise DrlrError(
            f"env.name={env_cfg['name']} is a gymnasium id, but the env config holds a project "
            f"task's keys ({', '.join(stray)}) that it would ignore: use env=gym "
            f"env.id={env_cfg['name']}"
        )
    return {"id": env_cfg["name"], "max_episode_steps": env_cfg.get("max_episode_steps")}


def observation_layout(env_cfg: Mapping[str, Any]) -> list[tuple[str, int]] | None:
    """How the task's Dict observation is flattened (``[(entry, size), ...]``); None: flat."""
    if "id" not in env_cfg and env_cfg["name"] in PROJECT_ENVS:
        return None
    return gym_layout(_gym_config(env_cfg))


def make_base_env(
    env_cfg: Mapping[str, Any],
    num_envs: int = 1,
    device: str = "cpu",
    seed: int = 0,
    render: bool = False,
) -> EnvBase:
    """The task without drlr's standard transforms (seeded); ``render`` enables rgb frames."""
    name = env_cfg.get("name")
    if "id" not in env_cfg and name in PROJECT_ENVS:
        task_kwargs = {k: v for k, v in env_cfg.items() if k not in _FACTORY_KEYS}
        env = resolve(PROJECT_ENVS[name])(
            num_envs=num_envs, seed=seed, device=device, **task_kwargs
        )
    else:
        env = make_gym_env(_gym_config(env_cfg), num_envs, device, render)
        env.set_seed(seed)
    return env


def make_env(
    env_cfg: Mapping[str, Any],
    num_envs: int = 1,
    device: str = "cpu",
    seed: int = 0,
    render: bool = False,
    extra_transforms: Sequence[Transform] = (),
) -> TransformedEnv:
    """The task with float32 observations, step counter, episode return and init tracker, then
    copies of ``extra_transforms`` (e.g. the training env's
    :class:`~drlr.selection.pi_episodes.PiEpisodes`)."""
    base = make_base_env(env_cfg, num_envs=num_envs, device=device, seed=seed, render=render)
    max_steps = env_cfg.get("max_episode_steps")
    extra = [t.clone() for t in extra_transforms]
    return TransformedEnv(
        base,
        Compose(
            DoubleToFloat(), StepCounter(max_steps=max_steps), RewardSum(), InitTracker(), *extra
        ),
    )


class EnvFactory:
    """Picklable ``make_env`` with bound arguments, for collector workers and evaluation.

    ``imports``: modules imported first, in whichever process makes the env (a collector worker
    included), for what they register: the run's ``algo.imports``
    (:mod:`drlr.config.code_imports`), so that a user's selection rule acts in the workers.
    """

    def __init__(
        self,
        env_cfg: Mapping[str, Any],
        num_envs: int = 1,
        device: str = "cpu",
        seed: int = 0,
        extra_transforms: Sequence[Transform] = (),
        imports: Sequence[str] = (),
    ):
        self.env_cfg = dict(env_cfg)
        self.num_envs, self.device, self.seed = num_envs, device, seed
        self.extra_transforms = tuple(extra_transforms)
        self.imports = tuple(imports)

    def __call__(self) -> TransformedEnv:
        import_modules(self.imports, "algo.imports")
        return make_env(
            self.env_cfg,
            num_envs=self.num_envs,
            device=self.device,
            seed=self.seed,
            extra_transforms=self.extra_transforms,
        )
