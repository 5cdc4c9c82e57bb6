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


def algo_overrides(program: str) -> list[str]:
    """The Hydra overrides of a benched algo: ``algo`` alone, or a variant ``algo:key=value[:...]``
    whose settings become ``algo.key=value`` (``drlr:rule=drlr_nearest:metric=mahalanobis`` is
    ``algo=drlr algo.rule=drlr_nearest algo.metric=mahalanobis``; ``+key=value`` adds a key the
    algo config lacks, ``+algo.key=value``), so that two settings of one algo can be timed side by
    side in one bench."""
    from drlr import DrlrError

    algo, *settings = program.split(":")
    bad = [s for s in settings if not s.partition("=")[0].lstrip("+") or "=" not in s]
    if not algo or bad:
        raise DrlrError(
            f"algos: {program!r} is not an algo or a variant of one: write algo:key=value"
            "[:key=value], e.g. drlr:rule=drlr_per_sample"
        )
    return [f"algo={algo}", *(f"+algo.{s[1:]}" if s[0] == "+" else f"algo.{s}" for s in settings)]


def compose_for(env: str, algo: str, extra: Sequence[str] = ()):
    """The full config ``drlr train`` composes for ``env`` and ``algo`` (an algo or a variant,
    :func:`algo_overrides`)."""
    from drlr.config import compose

    return compose([*env_overrides(env), *algo_overrides(algo), *extra])


def replay_capacity(cfg) -> int:
    """The online replay's capacity of a composed config (as ``drlr train`` sizes it)."""
    from drlr.run.assembly import DEFAULT_REPLAY_CAPACITY

    cap = cfg.replay.capacity or (cfg.env.get("task_defaults") or {}).get("replay_capacity")
    return int(cap or DEFAULT_REPLAY_CAPACITY)
