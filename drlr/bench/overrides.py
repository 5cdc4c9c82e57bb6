"""The composed configs of a benched env and algo (Hydra overrides of ``drlr train``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any


def as_list(value: Any) -> list[str]:
    """A comma-separated option (or a list) as a list of strings."""
    if isinstance(value, list | tuple):
        return [str(v) for v in value]
    return [v for v in str(value).split(",") if v]


def env_overrides(env: str) -> list[str]:
    """Hydra overrides selecting ``env``: a config of ``configs/env/`` or a gymnasium id."""
    from importlib.resources import files

    if (Path(str(files("drlr.configs"))) / "env" / f"{env}.yaml").exists():
        return [f"env={env}"]
    return ["env=pendulum", f"env.name={env}", "env.max_episode_steps=null"]


def compose_for(env: str, algo: str, extra: Sequence[str] = ()):
    """The full config ``drlr train`` composes for ``env`` and ``algo``."""
    from drlr.config import compose

    return compose([*env_overrides(env), f"algo={algo}", *extra])


def replay_capacity(cfg) -> int:
    """The online replay's capacity of a composed config (as ``drlr train`` sizes it)."""
    from drlr.run.assembly import DEFAULT_REPLAY_CAPACITY

    cap = cfg.replay.capacity or (cfg.env.get("task_defaults") or {}).get("replay_capacity")
    return int(cap or DEFAULT_REPLAY_CAPACITY)
