"""Which task a demo dataset was recorded on, and whether its rewards are the run's.

A demo file keeps the rewards of the env that recorded it. Every demo transition goes into the
online replay (``demos.prefill_replay: all``) and a TD3+BC reference learns from its rewards, so
demos recorded with another reward function of the same task (the open drawer's ``dense`` reward
for an ``env.reward=sparse`` run) would train the critic on two reward functions at once: on the
drawer the dense reward is 1.9 per step above the sparse one along the same trajectory.

Minari datasets written by ``drlr demos record`` store the recording env's config in their
metadata (``env``); :func:`check_demo_rewards` compares its ``reward`` with the run's. Datasets
without that record (``.npz``, LeRobot, Minari datasets from elsewhere) are not checked.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from drlr import DrlrError


def recorded_env(path: str | os.PathLike) -> dict[str, Any] | None:
    """The env config a Minari dataset was recorded with (its metadata's ``env``), else None."""
    meta = Path(path).expanduser() / "data" / "metadata.json"
    try:
        env = json.loads(json.loads(meta.read_text()).get("env") or "null")
    except (OSError, ValueError, AttributeError):
        return None
    return env if isinstance(env, dict) else None


def check_demo_rewards(path: str | os.PathLike, env_cfg: dict[str, Any]) -> None:
    """Refuse demos of this task recorded with another ``reward`` than the run's ``env.reward``."""
    recorded = recorded_env(path)
    if not recorded or recorded.get("name") != env_cfg.get("name"):
        return
    theirs, ours = recorded.get("reward"), env_cfg.get("reward")
    if isinstance(theirs, str) and isinstance(ours, str) and theirs != ours:
        raise DrlrError(
            f"{path}: these demos were recorded with env.reward={theirs} and this run trains "
            f"{env_cfg.get('name')} with env.reward={ours}, so the replay and the reference would "
            f"learn two reward functions; record demos on this task (`drlr demos record "
            f"env=<this task> env.reward={ours}`) and pass demos.path=<that dataset>"
        )
