"""Evaluation episodes: mean return, success rate, episode length, task metrics, optional video.

A policy is run for ``episodes`` complete episodes on a fresh, seeded environment under
deterministic exploration (the SAC mean action; no TD3 noise). Success is read from the env's
``success`` entry at the episode's last step when it has one (as ``train/success`` counts it),
else (``success_on_termination``) from ``terminated``; task
metrics (``env.task_metrics``, e.g. ``fill_rate``) are averaged over episode ends. Videos are
written as mp4 (imageio + ffmpeg) from the env's ``render()``. :func:`evaluate_policies` is the
protocol every method shares: the RL policy alone (``rl``, what is deployed) and, for methods with
a reference policy, the action selector (``hybrid``), from the same initial states;
:func:`evaluation_gaps` is the hybrid-minus-rl gap logged as ``eval/gap/<metric>``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

MAX_EPISODE_STEPS = 10_000


def render_frame(env: EnvBase) -> np.ndarray:
    """An RGB frame of the first sub-env (project envs' ``render``, gymnasium's rgb_array)."""
    base = env.base_env if hasattr(env, "base_env") else env
    if hasattr(base, "_env"):
        return np.asarray(base._env.render())
    return np.asarray(base.render())


def write_video(frames: list[np.ndarray], path: str | os.PathLike, fps: int = 30) -> Path:
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, [np.ascontiguousarray(f) for f in frames], fps=fps, macro_block_size=1)
    return path


def _episode_metrics(
    rollout: TensorDictBase, env: EnvBase, success_on_termination: bool
) -> dict[str, float]:
    nxt = rollout["next"]
    out = {"return": float(nxt["reward"].sum()), "episode_length": float(rollout.shape[-1])}
    if "success" in nxt.keys():  # the episode's last step, as train/success counts it
        out["success"] = float(nxt["success"][-1].any())
    elif success_on_termination:
        out["success"] = float(nxt["terminated"][-1].any())
    for key in getattr(env, "task_metrics", ()):
        if key in nxt.keys():
            out[key] = float(nxt[key][-1].float().mean())
    return out


def evaluate(
    policy: TensorDictModuleBase | Callable[[TensorDictBase], TensorDictBase],
    env: EnvBase,
    episodes: int,
    *,
    success_on_termination: bool = False,
    video_path: str | os.PathLike | None = None,
    video_fps: int = 30,
    max_steps: int | None = None,
) -> tuple[dict[str, float], list[TensorDictBase]]:
    """Run ``episodes`` episodes; return the averaged metrics and the rollouts.

    Metrics: ``return``, ``episode_length``, ``success`` (rate; when the env defines success) and the
    env's task metrics at episode end. A video of the first episode is written to ``video_path``.
    """
    per_episode, rollouts = [], []
    frames: list[np.ndarray] = []
    steps = max_steps or MAX_EPISODE_STEPS
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        for i in range(episodes):
            record = video_path is not None and i == 0
            callback = (lambda e, td: frames.append(render_frame(e))) if record else None
            td = env.reset()
            if record:
                frames.append(render_frame(env))
            rollout = env.rollout(
                steps,
                policy,
                break_when_any_done=True,
                auto_reset=False,
                tensordict=td,
                callback=callback,
            )
            if record:  # the rollout stops before calling back on the final step
                frames.append(render_frame(env))
            rollout = rollout.reshape(-1) if rollout.batch_dims > 1 else rollout
            per_episode.append(_episode_metrics(rollout, env, success_on_termination))
            rollouts.append(rollout)
    if video_path is not None and frames:
        write_video(frames, video_path, video_fps)
    keys = {k for m in per_episode for k in m}
    metrics = {k: float(np.mean([m[k] for m in per_episode if k in m])) for k in sorted(keys)}
    return metrics, rollouts


def evaluate_policies(
    policies: Mapping[str, TensorDictModuleBase],
    env: EnvBase,
    episodes: int,
    *,
    seed: int | None = None,
    success_on_termination: bool = False,
    video_path: str | os.PathLike | None = None,
    max_steps: int | None = None,
) -> dict[str, tuple[dict[str, float], list[TensorDictBase]]]:
    """One evaluation protocol for every method: each named policy runs :func:`evaluate`.

    ``policies`` is ``{"rl": pi}`` for methods without a reference, ``{"rl": pi, "hybrid":
    selector}`` for those with one (``Algorithm.extras["eval_policies"]``). With ``seed``, the env
    is re-seeded before each policy, so every policy starts from the same initial states. A video
    of each policy's first episode goes to ``<video_path stem>-<name>.mp4``.
    """
    results = {}
    for name, policy in policies.items():
        if seed is not None:
            env.set_seed(seed)
        video = None
        if video_path is not None:
            video = Path(video_path).with_name(f"{Path(video_path).stem}-{name}.mp4")
        results[name] = evaluate(
            policy,
            env,
            episodes,
            success_on_termination=success_on_termination,
            video_path=video,
            max_steps=max_steps,
        )
    return results


GAP_METRICS = ("return", "success")


def evaluation_gaps(
    metrics: Mapping[str, Mapping[str, float]], keys: tuple[str, ...] = GAP_METRICS
) -> dict[str, float]:
    """``{"eval/gap/<metric>": hybrid - rl}`` for each of ``keys`` both policies report.

    ``metrics`` maps a policy name to its averaged metrics (the first element of each
    :func:`evaluate_policies` result). Methods without a ``hybrid`` policy give ``{}``. A positive
    gap is what the selector's acting adds over the deployed policy pi alone.
    """
    rl, hybrid = metrics.get("rl"), metrics.get("hybrid")
    if rl is None or hybrid is None:
        return {}
    return {
        f"eval/gap/{k}": float(hybrid[k]) - float(rl[k]) for k in keys if k in rl and k in hybrid
    }


def format_evaluations(metrics: Mapping[str, Any], prefix: str = "eval/") -> list[str]:
    """One line per policy, ``rl: return=.. success=..``, from ``<prefix><policy>/<metric>`` entries."""
    groups: dict[str, dict[str, Any]] = {}
    for key, value in metrics.items():
        if key.startswith(prefix) and "/" in key[len(prefix) :]:
            name, metric = key[len(prefix) :].split("/", 1)
            groups.setdefault(name, {})[metric] = value
    return [f"{name}: {format_metrics(m)}" for name, m in groups.items()]


def format_metrics(metrics: Mapping[str, Any]) -> str:
    return "  ".join(
        f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in metrics.items()
    )
