"""Record scripted-expert demonstrations through a TorchRL collector into a Minari dataset.

``record_demos`` runs the task's scripted expert (:data:`drlr.envs.PROJECT_EXPERTS`), or a user's
policy function named ``expert=module:callable`` (:mod:`drlr.envs.callable_expert`), in a
``Collector``, cuts the collected frames into complete episodes (per sub-env, at ``done``) and
writes the first ``n`` of them with :func:`drlr.data.write_minari` (``fmt="lerobot"``: a LeRobot
dataset, :func:`drlr.data.lerobot_io.write_lerobot`).
"""

from __future__ import annotations

import inspect
import shutil
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase

from drlr import DrlrError
from drlr.data import EPISODE_KEYS, write_minari
from drlr.envs import PROJECT_EXPERTS, EnvFactory, make_env, observation_layout, resolve
from drlr.envs.callable_expert import CallableExpert
from drlr.files.write_errors import SPACE_HINT, require_room, write_failure_reason


def _build_expert(
    env_cfg: Mapping[str, Any], env: EnvBase, expert: str | None, **expert_kwargs: Any
) -> TensorDictModuleBase:
    if expert is not None:
        kwargs = {k: v for k, v in expert_kwargs.items() if k in ("noise", "seed")}
        return CallableExpert(expert, env, **kwargs)
    cls = resolve(PROJECT_EXPERTS[env_cfg["name"]])
    _check_expert_options(env_cfg["name"], cls, expert_kwargs)
    return cls(env, **expert_kwargs)


def _check_expert_options(name: str, cls: type, expert_kwargs: Mapping[str, Any]) -> None:
    """One clear line for an option the task's scripted expert does not take (e.g. ``quality``,
    the open drawer's demo quality, on the bucket), instead of a TypeError from its constructor."""
    params = inspect.signature(cls).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    unknown = [k for k in expert_kwargs if k not in params]
    if unknown:
        takes = ", ".join(k for k in params if k not in ("self", "env"))
        hint = (
            " (quality=expert|noisy|mixed50 is the open drawer's)" if "quality" in unknown else ""
        )
        raise DrlrError(
            f"the scripted expert of env={name} has no option {', '.join(unknown)}; it takes "
            f"{takes}{hint}"
        )


def make_expert(
    env_cfg: Mapping[str, Any],
    env: EnvBase | None = None,
    expert: str | None = None,
    **expert_kwargs: Any,
) -> TensorDictModuleBase:
    """The task's scripted expert, or ``expert`` (``module:callable``, a policy function),
    built against ``env`` (or a temporary instance of it)."""
    name = env_cfg["name"]
    if expert is None and name not in PROJECT_EXPERTS:
        raise DrlrError(
            f"no scripted expert for env={name}: pass your own as expert=module:callable "
            f"(docs/envs/gym.md); drlr's experts exist for {', '.join(sorted(PROJECT_EXPERTS))}"
        )
    if env is not None:
        return _build_expert(env_cfg, env, expert, **expert_kwargs)
    env = make_env(env_cfg)
    try:
        return _build_expert(env_cfg, env, expert, **expert_kwargs)
    finally:
        env.close()


class EpisodeSplitter:
    """Accumulates collector batches ``[T]`` or ``[N, T]`` and emits complete episodes ``[T_ep]``."""

    def __init__(self) -> None:
        self.pending: dict[int, list[TensorDictBase]] = {}
        self.episodes: list[TensorDictBase] = []

    def add(self, batch: TensorDictBase) -> None:
        batch = batch.unsqueeze(0) if batch.batch_dims == 1 else batch.reshape(-1, batch.shape[-1])
        for i in range(batch.shape[0]):
            row = batch[i]
            ends = row["next", "done"].reshape(-1).nonzero().reshape(-1).tolist()
            start = 0
            for end in ends:
                self.episodes.append(torch.cat([*self.pending.pop(i, []), row[start : end + 1]], 0))
                start = end + 1
            if start < row.shape[0]:
                self.pending.setdefault(i, []).append(row[start:])


def collect_episodes(
    env_cfg: Mapping[str, Any], policy: TensorDictModuleBase, n: int, seed: int, max_frames: int
) -> list[TensorDictBase]:
    """Run ``policy`` in a collector until ``n`` complete episodes exist (at most ``max_frames``)."""
    num_envs = int(env_cfg.get("num_envs", 1))
    collector = Collector(
        EnvFactory(env_cfg, num_envs=num_envs, seed=seed),
        policy,
        frames_per_batch=max(200, 50 * num_envs),
        total_frames=max_frames,
        auto_register_policy_transforms=False,
    )
    collector.set_seed(seed)
    splitter = EpisodeSplitter()
    try:
        for batch in collector:
            splitter.add(batch)
            if len(splitter.episodes) >= n:
                break
    finally:
        collector.shutdown()
    if len(splitter.episodes) < n:
        raise DrlrError(
            f"only {len(splitter.episodes)} of {n} episodes finished within {max_frames} frames; raise max_frames"
        )
    return splitter.episodes[:n]


def record_demos(
    env_cfg: Mapping[str, Any],
    n: int,
    out: str | Path,
    seed: int = 0,
    max_frames: int = 200_000,
    expert: str | None = None,
    fmt: str = "minari",
    **expert_kwargs: Any,
) -> tuple[Path, list[TensorDictBase]]:
    """Record ``n`` expert episodes of ``env_cfg`` into a Minari (``fmt="lerobot"``: LeRobot)
    dataset at ``out``.

    ``expert``: a user's policy function ``module:callable`` instead of the task's scripted expert.
    The dataset's metadata names the observation layout (``obs_keys``) of a Dict-observation env.
    """
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise DrlrError(f"{out} already exists; choose another out=<path> or remove it")
    env = make_env(env_cfg)
    try:
        policy = make_expert(env_cfg, env, expert, seed=seed, **expert_kwargs)
        low, high = env.action_spec_unbatched.space.low, env.action_spec_unbatched.space.high
    finally:
        env.close()
    episodes = collect_episodes(env_cfg, policy, n, seed, max_frames)
    quality = expert_kwargs.get("quality", "expert")
    metadata = {
        "env": dict(env_cfg),
        "expert": expert or PROJECT_EXPERTS[env_cfg["name"]],
        "expert_kwargs": expert_kwargs,
        "seed": seed,
    }
    layout = observation_layout(env_cfg)
    if layout is not None:
        metadata["obs_keys"] = [name for name, _ in layout]
    dataset_id = f"drlr/{env_cfg['name']}/{quality}-v0"
    require_room(out, _dataset_bytes(episodes), f"the dataset of {len(episodes)} episodes")
    with _nothing_left_on_failure(out):
        if fmt == "lerobot":
            from drlr.data.lerobot_io import write_lerobot

            path = write_lerobot(
                out, episodes, dataset_id, metadata={"dataset_id": dataset_id, **metadata}
            )
            return path, [ep.select(*EPISODE_KEYS) for ep in episodes]
        episodes = [ep.select(*EPISODE_KEYS) for ep in episodes]
        path = write_minari(out, episodes, dataset_id, low, high, metadata)
    return path, episodes


def _dataset_bytes(episodes: list[TensorDictBase]) -> int:
    """About what the dataset takes on disk: twice its tensors (float64 rewards, episode
    metadata), plus the fixed cost of an HDF5 file."""
    tensors = sum(t.numel() * t.element_size() for ep in episodes for t in ep.values(True, True))
    return 2 * tensors + 64 * 1024


@contextmanager
def _nothing_left_on_failure(out: Path) -> Iterator[None]:
    """A dataset whose write fails (a full disk, a quota, a file-size limit, no permission) is
    removed, so that no half-written dataset looks like a recording; one line says why."""
    existed = out.exists()
    try:
        yield
    except OSError as exc:
        if existed:
            for child in out.iterdir():
                shutil.rmtree(child) if child.is_dir() else child.unlink()
        else:
            shutil.rmtree(out, ignore_errors=True)
        raise DrlrError(
            f"the demos were not written ({write_failure_reason(exc)}); nothing was kept at "
            f"{out}: {SPACE_HINT} and record them again"
        ) from exc
