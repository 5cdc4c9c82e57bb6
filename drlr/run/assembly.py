"""Assembly helpers a run, ``drlr eval``, ``drlr export``, ``drlr bench`` and ``drlr ref train`` share: seeding,
the run's demos and their prefill of the replay, the reference policy (loaded or trained), the algorithm.

:func:`build_agent` is the one build order of a trained or training agent (the reference policy,
then the algorithm around it): :class:`drlr.run.training.TrainingRun` and
:func:`drlr.run.inference.load_agent` (``drlr eval``, ``drlr export``) both call it."""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from drlr import DrlrError
from drlr.config.code_imports import import_run_modules
from drlr.config.compose import plain
from drlr.config.loss_options import LossOptions
from drlr.data import (
    fingerprint,
    load_demos,
)
from drlr.data.demo_task import check_demo_rewards
from drlr.envs import observation_layout
from drlr.losses import Algorithm, BuildContext, check_loss, make_algorithm
from drlr.run.placement import CPU, place_algorithm, place_modules

DEFAULT_REPLAY_CAPACITY = 1_000_000


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def shipped_demo_folders(env_name: str, reward: str | None = None) -> list[Path]:
    """The demo datasets that ship with drlr for a task, the run's own first:
    ``demos/<name>_<reward>`` where the task's reward kind has demos of its own (the sparse open
    drawer: the same 30 episodes as ``demos/open_drawer``, recorded with the sparse reward), then
    ``demos/<name>``."""
    from importlib.resources import files

    root = Path(str(files("drlr.envs"))) / "demos"
    names = ([f"{env_name}_{reward}"] if isinstance(reward, str) else []) + [env_name]
    return [root / name for name in names if (root / name).exists()]


def shipped_demos(env_name: str, reward: str | None = None) -> Path | None:
    """The demo dataset a run of this task trains on when ``demos.path`` is null, if any."""
    folders = shipped_demo_folders(env_name, reward)
    return folders[0] if folders else None


def prefill_setting(cfg: DictConfig) -> int | str:
    """``demos.prefill_replay``, else the algo's: ``"all"`` or a number of demo transitions."""
    n = cfg.demos.prefill_replay
    n = cfg.algo.get("prefill_replay", 0) if n is None else n
    return "all" if n == "all" else int(n)


def prefill_size(cfg: DictConfig, demo_rows: int) -> int:
    """How many of the ``demo_rows`` demo transitions are copied into the online replay before
    training. ``all`` is the authors' code (``algorithms/DRLR.py``, ``init()``): every transition
    of the demo file; a number copies the first N rows (fewer if the demos have fewer)."""
    n = prefill_setting(cfg)
    return demo_rows if n == "all" else min(n, demo_rows)


def prefill_replay(replay, demos, cfg: DictConfig, capacity: int) -> int:
    """Copy :func:`prefill_size` demo transitions (tagged ``is_demo``) into the online replay, where
    the critics and the actor train on them like on online rows; returns how many."""
    n = prefill_size(cfg, demos.shape[0])
    if n > capacity:
        raise DrlrError(
            f"the replay prefill ({n} demo transitions) exceeds the replay capacity {capacity}: "
            f"raise replay.capacity or set demos.prefill_replay to at most {capacity}"
        )
    if n:
        replay.extend(demos[:n].clone())
    return n


def random_frames(cfg: DictConfig) -> int:
    """Uniform-random warm-up frames: ``init_random_frames``, else the algo's (0 with a reference)."""
    n = cfg.init_random_frames
    return int(cfg.algo.get("init_random_frames", 600) if n is None else n)


def needs_demos(cfg: DictConfig) -> bool:
    algo = cfg.algo
    return bool(
        algo.get("uses_reference", False) or algo.get("demo_batch_size", 0) or prefill_setting(cfg)
    )


def demo_rewards_used(cfg: DictConfig) -> bool:
    """Whether a run learns from its demos' rewards: demo transitions in the online replay, demo
    rows of the batches that train a loss (``demos_in_loss``, ``demos_in_critic``; otherwise they
    are only the states of the comparison), or a TD3+BC reference trained at the start (a BC
    reference reads actions only)."""
    algo = cfg.algo
    td3bc = algo.get("uses_reference", False) and cfg.ref.get("kind") == "td3bc"
    options = LossOptions.from_config(algo)
    rows_train = bool(options.demos_in_loss) or options.demos_in_critic
    return bool(prefill_setting(cfg) or (algo.get("demo_batch_size", 0) and rows_train) or td3bc)


def resolve_demo_path(cfg: DictConfig) -> Path:
    path = cfg.demos.path or shipped_demos(cfg.env.name, cfg.env.get("reward"))
    if path is None:
        raise DrlrError(
            f"algo={cfg.algo.name} needs demonstrations and none ship for env={cfg.env.name}: "
            "record some with `drlr demos record` and pass demos.path=<dataset>"
        )
    return Path(path)


def load_run_demos(
    cfg: DictConfig,
    obs_dim: int,
    action_shape: Any,
    check_rewards: bool = False,
    trained_on: str | None = None,
):
    """The run's demo transitions, or None when the algorithm needs none.

    ``action_shape``: the env's action spec (its box bounds the demo actions; ``demos.clip_actions``
    clips instead of refusing) or a shape. ``check_rewards`` (training): demos of this task recorded
    with another reward kind are refused (:func:`drlr.data.demo_task.check_demo_rewards`).
    ``trained_on`` (loading a trained agent): the fingerprint of the demos its reference was trained
    on; with ``demos.path`` null, the shipped dataset of that fingerprint is read, so that a run
    from before a task shipped demos of its own reward kind still opens."""
    if not needs_demos(cfg):
        return None
    layout = observation_layout(plain(cfg.env))  # how Dict demos are flattened, as the env
    clip = bool(cfg.demos.get("clip_actions", False))
    keys = cfg.demos.get("lerobot_state_keys")  # a LeRobot dataset's observation features
    paths = [resolve_demo_path(cfg)]
    if trained_on and not cfg.demos.path:
        paths += shipped_demo_folders(cfg.env.name, cfg.env.get("reward"))[1:]
    check_rewards = check_rewards and demo_rewards_used(cfg)
    for path in paths:
        if check_rewards:
            check_demo_rewards(path, plain(cfg.env))
        demos = load_demos(path, (obs_dim,), action_shape, layout, clip, lerobot_state_keys=keys)
        if trained_on is None or fingerprint(demos) == trained_on:
            break
    return demos


def run_reference(
    cfg: DictConfig, run_dir: Path, demos, obs_dim: int, action_spec, train_missing: bool = True
):
    """Load the reference policy (config path, else the run's own), or train and save one.

    ``train_missing=False`` (loading a trained agent): a run without its reference is refused
    instead, since a new reference would not be the one the agent was trained with.
    """
    if not cfg.algo.get("uses_reference", False):
        return None
    from drlr.reference import policy as ref

    fp = fingerprint(demos)
    own = run_dir / "reference.pt"
    path = cfg.reference.checkpoint or (own if own.exists() else None)
    if path:
        return ref.load_reference(path, obs_dim, action_spec, fingerprint=fp)
    if not train_missing:
        raise DrlrError(
            f"{own} is missing: algo {cfg.algo.name!r} acts with the reference policy it was "
            "trained with, and opening a run never writes into it: copy the run's reference.pt "
            f"back, or train one with `drlr ref train env={cfg.env.name} demos=<the run's demos> "
            "out=<file>` and pass it with reference.checkpoint=<file>"
        )
    ref_cfg = ref.task_ref_config(plain(cfg.ref), plain(cfg.env))
    return train_or_fetch_reference(cfg, ref_cfg, demos, fp, own, obs_dim, action_spec)


def train_or_fetch_reference(
    cfg: DictConfig, ref_cfg, demos, fp: str, own: Path, obs_dim: int, action_spec
):
    """Train mu and save it as ``own``; with ``reference.cache_dir``, copy the cached one of the
    same inputs instead, leaving torch's generator as training would (:mod:`drlr.reference.cache`),
    else store the new one there."""
    from drlr.reference import policy as ref
    from drlr.reference.cache import cache_key, reference_cache

    cache = reference_cache(cfg.reference.get("cache_dir"))
    key = cache_key(ref_cfg, fp, int(cfg.seed), obs_dim, action_spec) if cache else ""
    rng_after_training = cache.fetch(key, own) if cache else None
    if rng_after_training is not None:
        module = ref.load_reference(own, obs_dim, action_spec, fingerprint=fp)
        torch.set_rng_state(rng_after_training)
        return module
    module = ref.train_reference(ref_cfg, demos, obs_dim, action_spec, seed=int(cfg.seed))
    ref.save_reference(own, module, ref_cfg, fp, obs_dim, action_spec)
    if cache:
        cache.store(key, own)
    return module


def build_algorithm(cfg: DictConfig, obs_dim: int, action_spec, demos, reference) -> Algorithm:
    ctx = BuildContext(
        task_defaults=plain(cfg.env.get("task_defaults") or {}),
        demo_states=None if demos is None else demos["observation"],
        reference=reference,
    )
    algorithm = make_algorithm(plain(cfg.algo), obs_dim, action_spec, ctx)
    check_loss(algorithm.loss, plain(cfg.algo))  # the loss contract, once (losses/contract.py)
    return algorithm


@dataclass
class Agent:
    """What :func:`build_agent` builds: the reference policy (None without one) and the algorithm."""

    reference: Any
    algorithm: Algorithm


def build_agent(
    cfg: DictConfig,
    run_dir: Path,
    obs_dim: int,
    action_spec,
    demos,
    train_missing: bool = True,
    device: torch.device = CPU,
) -> Agent:
    """The reference policy of the run (:func:`run_reference`: loaded, else trained and saved in
    ``run_dir`` when ``train_missing``), then the algorithm built around it and the demos, both
    moved to ``device`` (:mod:`drlr.run.placement`). The config's ``algo.imports`` are imported
    first (a saved run's only after its code check, :mod:`drlr.config.code_imports`)."""
    import_run_modules(cfg)
    reference = run_reference(cfg, run_dir, demos, obs_dim, action_spec, train_missing)
    algorithm = build_algorithm(cfg, obs_dim, action_spec, demos, reference)
    place_modules(device, reference)
    place_algorithm(algorithm, device)
    return Agent(reference, algorithm)
