"""Build a TorchRL collector from a ``collector`` config.

``kind`` selects TorchRL's single-process ``Collector``, ``MultiSyncCollector`` or
``MultiAsyncCollector`` with ``num_workers`` spawned worker processes, each running
``env.num_envs`` environments. The first ``init_random_frames`` frames come from a uniform random
policy (warm-up). The behaviour policy is an ``nn.Module``: every parameter and buffer it holds
(the actor, and for DRLR the target critic, the reference policy and the demo states) is shipped to
the workers by ``collector.update_policy_weights_()``, which the trainer calls after each update round.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import BaseCollector, Collector, MultiAsyncCollector, MultiSyncCollector
from torchrl.envs import EnvBase

from drlr import DrlrError

COLLECTOR_KINDS = ("single", "multisync", "multiasync", "ray")


def make_collector(
    collector_cfg: Mapping[str, Any],
    env_fn: Callable[[], EnvBase],
    policy: TensorDictModuleBase,
    *,
    total_frames: int,
    init_random_frames: int = 0,
    devices: Mapping[str, Any] | None = None,
) -> BaseCollector:
    """A collector yielding ``frames_per_batch`` frames per iteration until ``total_frames``.

    ``env_fn`` must be picklable (workers are spawned): use :class:`drlr.envs.EnvFactory`.
    ``devices``: TorchRL's ``policy_device``, ``env_device`` and ``storing_device`` for a learner
    off the CPU (``drlr.run.placement.collector_devices``); none: TorchRL's defaults.
    """
    kind = collector_cfg["kind"]
    frames_per_batch = int(collector_cfg["frames_per_batch"])
    if frames_per_batch < 2:
        # TorchRL 0.14.1's collector dies with SIGFPE (integer division by zero while stacking
        # the rollout) on one-frame batches: refuse them with a line instead of a crash.
        raise DrlrError(
            f"collector.frames_per_batch must be >= 2, got {frames_per_batch} (TorchRL's collector "
            "crashes on one-frame batches); use 2 for updates after nearly every env step"
        )
    common = dict(
        frames_per_batch=frames_per_batch,
        total_frames=int(total_frames),
        init_random_frames=int(init_random_frames) or None,
        auto_register_policy_transforms=False,
        **dict(devices or {}),
    )
    if kind == "single":
        return Collector(env_fn, policy, **common)
    if kind == "ray":
        from drlr.collectors.ray import make_ray_collector

        return make_ray_collector(collector_cfg, env_fn, policy, common)
    workers = int(collector_cfg.get("num_workers", 2))
    if workers < 1:
        raise DrlrError(f"collector.num_workers must be >= 1, got {workers}")
    if kind == "multisync":
        return MultiSyncCollector([env_fn] * workers, policy, cat_results="stack", **common)
    if kind == "multiasync":
        return MultiAsyncCollector([env_fn] * workers, policy, **common)
    raise DrlrError(f"unknown collector.kind {kind!r}: choose one of {', '.join(COLLECTOR_KINDS)}")
