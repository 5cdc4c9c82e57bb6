"""Any gymnasium task from an ``env`` config (``env=gym``; docs/envs/gym.md).

The config keys (:data:`GYM_KEYS`, all documented in ``configs/env/gym.yaml``):

- ``id``: a gymnasium id, or gymnasium's ``module:id`` form (the module is imported first);
- ``imports``: modules imported before the registry lookup (packages that register their envs
  on import); gymnasium-robotics is imported when an id is not found without it;
- ``kwargs``: keyword arguments of ``gymnasium.make``;
- ``max_episode_steps``: the time limit (passed to ``gymnasium.make``; null: the registered one);
- ``obs_keys``: the entries of a Dict observation that are flattened, in order (null: all; see
  :mod:`drlr.data.obs_layout`);
- ``success_key``: the ``info`` entry read into ``success`` (null: ``is_success`` or ``success``
  when the task has one; :mod:`drlr.envs.gym_success`);
- ``name`` (a label for run directories and datasets; the id by default), ``num_envs``,
  ``success_on_termination``: as for every task.

Any other key is an error. The env is a TorchRL ``GymWrapper`` around ``gymnasium.make``, its
observation a float32 ``observation`` vector and its action a ``Bounded`` box.
"""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
from torchrl.envs import EnvBase, GymWrapper, SerialEnv

from drlr import DrlrError
from drlr.config.code_imports import import_module, import_modules
from drlr.envs.gym_obs import Layout, flatten_observation
from drlr.envs.gym_success import SuccessReader, success_key

GYM_KEYS = (
    "name",
    "id",
    "kwargs",
    "imports",
    "max_episode_steps",
    "obs_keys",
    "success_key",
    "num_envs",
    "success_on_termination",
)


def check_keys(env_cfg: Mapping[str, Any]) -> None:
    """Refuse keys that ``env=gym`` does not use (a misspelt key would be silently dropped)."""
    unknown = [k for k in env_cfg if k not in GYM_KEYS]
    if unknown:
        raise DrlrError(
            f"unknown env key {unknown[0]!r} for env=gym: its keys are {', '.join(GYM_KEYS)} "
            "(arguments of the task go in env.kwargs, e.g. +env.kwargs.reward_type=dense)"
        )


def _register_gymnasium_robotics() -> None:
    """Import gymnasium-robotics (a dependency), without its import-time notice on stderr."""
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            import gymnasium_robotics
    except ImportError:
        return
    gym.register_envs(gymnasium_robotics)


def resolve_id(env_id: str, imports: list[str] | tuple[str, ...] = ()) -> str:
    """The registered id of ``env_id`` after its imports (``module:id`` imports ``module``)."""
    import_modules(imports, "env.imports")
    module, sep, name = str(env_id).rpartition(":")
    if sep:
        import_module(module, f"env.id={env_id}")
    if name not in gym.registry:
        _register_gymnasium_robotics()
    if name not in gym.registry:
        raise DrlrError(
            f"unknown environment {name!r}: not a registered gymnasium id; if a package registers "
            f"it on import, add env.imports=[<module>] or write env.id=<module>:{name}"
        )
    return name


def make_gym(env_cfg: Mapping[str, Any], render: bool = False) -> tuple[gym.Env, Layout | None]:
    """The gymnasium env of ``env_cfg`` with a flat Box observation, and its Dict layout."""
    name = resolve_id(env_cfg["id"], env_cfg.get("imports") or ())
    kwargs = dict(env_cfg.get("kwargs") or {})
    if render:
        kwargs.setdefault("render_mode", "rgb_array")
    if env_cfg.get("max_episode_steps"):
        kwargs["max_episode_steps"] = int(env_cfg["max_episode_steps"])
    try:
        env = gym.make(name, **kwargs)
    except (TypeError, ValueError, gym.error.Error) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise DrlrError(
            f"gymnasium.make({name!r}, **{kwargs}) failed ({type(exc).__name__}: {first}); "
            "check env.kwargs"
        ) from exc
    if not isinstance(env.action_space, gym.spaces.Box):
        env.close()
        raise DrlrError(
            f"{name} has a {type(env.action_space).__name__} action space: drlr needs a Box"
        )
    try:
        return flatten_observation(env, env_cfg.get("obs_keys"))
    except DrlrError as exc:
        env.close()
        raise DrlrError(f"{name}: {exc}") from None


_LAYOUTS: dict[str, Layout | None] = {}


def gym_layout(env_cfg: Mapping[str, Any]) -> Layout | None:
    """The Dict layout of the task's observation (``None``: a plain Box), without a TorchRL env."""
    key = json.dumps(dict(env_cfg), sort_keys=True, default=repr)
    if key not in _LAYOUTS:
        env, layout = make_gym(env_cfg)
        env.close()
        _LAYOUTS[key] = layout
    return None if _LAYOUTS[key] is None else list(_LAYOUTS[key])


def make_gym_task(env_cfg: Mapping[str, Any], device: str = "cpu", render: bool = False) -> EnvBase:
    """One TorchRL env of the task, with the ``success`` entry when the task reports success."""
    env, _ = make_gym(env_cfg, render)
    key = success_key(env, env_cfg.get("success_key"), str(env_cfg["id"]))
    wrapped = GymWrapper(env, device=device)
    if key is not None:
        wrapped.set_info_dict_reader(SuccessReader(key))
    return wrapped


class GymTaskFactory:
    """Picklable zero-argument factory (collector workers are spawned, closures do not pickle)."""

    def __init__(self, env_cfg: Mapping[str, Any], device: str) -> None:
        self.env_cfg, self.device = dict(env_cfg), device

    def __call__(self) -> EnvBase:
        return make_gym_task(self.env_cfg, self.device)


def make_gym_env(
    env_cfg: Mapping[str, Any], num_envs: int = 1, device: str = "cpu", render: bool = False
) -> EnvBase:
    """``num_envs`` copies of the task (a ``SerialEnv`` when more than one)."""
    if num_envs > 1:
        return SerialEnv(num_envs, GymTaskFactory(env_cfg, device))
    return make_gym_task(env_cfg, device, render)
