"""Exact resume: what a bitwise-identical continuation of a run needs beyond its networks.

Every checkpoint holds the networks, optimisers, loss state, replay buffer (rows, priorities,
writer cursor), counters, schedules and the global Python, NumPy and torch generators
(:mod:`drlr.run.checkpoint`, :meth:`drlr.run.training.TrainingRun.state_dict`). That alone resumes with
a new training episode and a freshly seeded env, so the run continues on other data. With the
single-process collector (``collector=single``) the checkpoint also holds
:func:`collector_state`:

- the training env's full state (:meth:`get_exact_state` of the task: simulator, per-episode task
  state, its own generators),
- the collector's carried tensordict: the half-finished episode's last step, with the state of
  the TorchRL transforms that lives in it (``step_count``, ``episode_reward``, ``is_init``),
- the collector's frame and iteration counters and its trajectory-id counter.

A run resumed from such a checkpoint continues the same episode on the same random streams, and
with ``threads=1`` ends bitwise-identical to an uninterrupted run of the same seed
(``tests/test_exact_resume.py``).

An env takes part by defining ``get_exact_state() -> dict`` (tensors, numbers, strings, lists and
dicts of them: what ``torch.load(weights_only=True)`` rebuilds) and ``set_exact_state(state)``;
the project tasks do. A gymnasium env (its state cannot be exported in general) or a
multi-process collector gives no state: such runs, and checkpoints written before this module,
resume as before, and one line on stderr says that the resume is not exact and why.
"""

from __future__ import annotations

import sys
from typing import Any

from tensordict import TensorDict
from torchrl.collectors import BaseCollector, Collector
from torchrl.envs import EnvBase, TransformedEnv

from drlr import DrlrError


def task_env(env: EnvBase) -> EnvBase:
    """The task under the TorchRL transforms (``TransformedEnv.base_env``, recursively)."""
    while isinstance(env, TransformedEnv):
        env = env.base_env
    return env


def not_exact_reason(collector: BaseCollector) -> str | None:
    """Why the collector's state cannot be saved exactly; None when it can."""
    if type(collector) is not Collector:
        return f"the {type(collector).__name__} runs its envs in other processes (use collector=single)"
    env = task_env(collector.env)
    if not callable(getattr(env, "set_exact_state", None)):
        return f"the env {type(env).__name__} cannot save its state (no get_exact_state)"
    return None


def collector_state(collector: BaseCollector) -> dict[str, Any] | None:
    """The single collector's env state, carried tensordict and counters; None when
    :func:`not_exact_reason` names a reason."""
    if not_exact_reason(collector) is not None:
        return None
    state = {
        "env": task_env(collector.env).get_exact_state(),
        "transforms": dict(collector.env.transform.state_dict()),
        "carrier": collector._carrier.to_dict(),
        "frames": int(collector._frames),
        "iter": int(collector._iter),
    }
    if collector.track_traj_ids:
        state["traj_pool"] = collector._traj_pool.state_dict()
    return state


def align_frames(collector: BaseCollector, frames: int, total_frames: int, random_frames: int):
    """Count the resumed single collector's frames from the run's start, as an uninterrupted one.

    The resumed collector is built for the frames left; TorchRL's ``Trainer`` compares the run's
    frames with ``collector.init_random_frames``, so both must be on the run's frame grid (else a
    run resumed during the random warm-up starts its updates early).
    """
    if type(collector) is Collector:
        collector.total_frames = int(total_frames)
        collector.init_random_frames = int(random_frames)
        collector._frames = int(frames)


def restore_collector(collector: BaseCollector, state: dict[str, Any] | None) -> None:
    """Load :func:`collector_state` into a freshly built collector of the same config."""
    env = task_env(collector.env)
    env.set_exact_state(state["env"])
    collector.env.transform.load_state_dict(state["transforms"])
    old = collector._carrier
    carrier = TensorDict(state["carrier"], batch_size=old.batch_size, device=old.device)
    if not set(old.keys(True, True)) <= set(carrier.keys(True, True)):  # a reset's entries
        raise DrlrError(
            "the checkpoint's collector state has other entries than this env's: resume with the "
            "run's own env config"
        )
    collector._carrier = carrier
    collector._frames, collector._iter = state["frames"], state["iter"]
    if "traj_pool" in state and collector.track_traj_ids:
        collector._traj_pool.load_state_dict(state["traj_pool"])


def resume_collector(collector: BaseCollector, saved: dict[str, Any], where: str) -> bool:
    """Restore the collector from a checkpoint's state when it holds an exact one (True), else
    say in one line on stderr why the resumed run will differ from an uninterrupted one."""
    state = saved.get("exact_collector")
    if state is not None and not_exact_reason(collector) is None:
        restore_collector(collector, state)
        return True
    reason = not_exact_reason(collector) or (
        "the checkpoint has no env and collector state (written by an older drlr)"
        if "exact_collector" not in saved
        else "the run that wrote it could not save its env state"
    )
    print(
        f"drlr: resuming {where} with new training episodes, not exactly: {reason}",
        file=sys.stderr,
    )
    return False
