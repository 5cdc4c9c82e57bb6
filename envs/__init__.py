"""Task environments (TorchRL ``EnvBase``) and their scripted experts.

``make_env(env_cfg, num_envs, device, seed)`` builds any gymnasium Box task or a project task
by name; see :mod:`drlr.envs.factory`.
"""

from drlr.envs.factory import (
    PROJECT_ENVS,
    PROJECT_EXPERTS,
    EnvFactory,
    make_base_env,
    make_env,
    observation_layout,
    resolve,
)

__all__ = [
    "PROJECT_ENVS",
    "PROJECT_EXPERTS",
    "resolve",
    "EnvFactory",
    "make_base_env",
    "make_env",
    "observation_layout",
]
