"""``collector=ray``: TorchRL's ``RayCollector``, one remote collector per Ray worker.

Each of ``num_workers`` Ray actors builds the env from the picklable env factory and a copy of the
behaviour policy, and runs a TorchRL ``Collector``; every update round the learner collects
``frames_per_batch`` frames split evenly across them (synchronous: one batch per round, as
``multisync``). ``update_policy_weights_()`` (called by the trainer after each update round)
ships every parameter and buffer of the policy: the actor, and for DRLR / IBRL the reference
policy, the target critic parameters, the demo states and the selector's cached demo-side
value (:class:`drlr.selection.ActionSelector`).

``address: null`` starts a local Ray cluster of ``num_cpus`` CPUs for the run and stops it at
the end; on a cluster, pass its address (``collector.address=auto`` on a cluster node, or
``ray://<head>:10001``). ``verify_weights: true`` hashes the policy on every worker after each
weight update and stops the run if one differs from the learner's (:attr:`weight_checks`).
``connect_timeout`` (seconds) is how long the learner waits for the workers to join the weight
sync; TorchRL 0.14.1 fixes it at 60 s in ``torchrl.weight_update._ray._DIST_TIMEOUT``, which a
loaded machine can exceed while the workers start, so drlr sets that module value (the
learner's side of the rendezvous) before building the collector.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping
from datetime import timedelta
from typing import Any

from torch import nn
from torchrl.envs import EnvBase

from drlr import DrlrError

try:
    from torchrl.collectors.distributed import RayCollector
except ImportError:  # pragma: no cover (torchrl always ships it; ray is optional)
    RayCollector = object  # type: ignore[misc,assignment]

INSTALL_HINT = "pip install 'drlr[ray]'"


def policy_hash(policy: nn.Module) -> str:
    """SHA-256 (16 hex digits) of every parameter and buffer of ``policy``, in order (buffers
    outside the state dict included: the selector's demo-side value)."""
    digest = hashlib.sha256()
    tensors = [*policy.named_parameters(), *policy.named_buffers()]
    for name, tensor in tensors:
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


class DrlrRayCollector(RayCollector):
    """``RayCollector`` that can check, after each weight update, what the workers act with."""

    def __init__(self, env_fns, policy: nn.Module, *, verify_weights: bool = False, **kwargs):
        super().__init__(env_fns, policy, **kwargs)
        self.learner_policy, self.verify_weights = policy, verify_weights
        self.weight_checks: list[tuple[str, list[str]]] = []  # (learner, each worker)

    def worker_policy_hashes(self) -> list[str]:
        """:func:`policy_hash` of the policy every remote collector acts with (each worker's
        policy is sent back whole and hashed here)."""
        return [policy_hash(p) for p in self.get_distant_attr("policy")]

    def update_policy_weights_(self, *args: Any, **kwargs: Any) -> None:
        super().update_policy_weights_(*args, **kwargs)
        if not self.verify_weights:
            return
        local, remote = policy_hash(self.learner_policy), self.worker_policy_hashes()
        self.weight_checks.append((local, remote))
        if any(h != local for h in remote):
            raise DrlrError(
                f"collector=ray: after a weight update the workers act with policies {remote}, "
                f"the learner's is {local}"
            )


def _set_connect_timeout(seconds: float) -> None:
    """The learner's wait for the workers at the weight-sync rendezvous (see the module docstring)."""
    from torchrl.weight_update import _ray as ray_sync

    ray_sync._DIST_TIMEOUT = timedelta(seconds=seconds)


def make_ray_collector(
    collector_cfg: Mapping[str, Any],
    env_fn: Callable[[], EnvBase],
    policy: nn.Module,
    common: Mapping[str, Any],
) -> DrlrRayCollector:
    """The Ray collector of ``collector_cfg`` (``configs/collector/ray.yaml``)."""
    try:
        import ray  # noqa: F401
    except ImportError as exc:
        raise DrlrError(f"collector=ray needs ray: {INSTALL_HINT}") from exc
    workers = int(collector_cfg.get("num_workers", 2))
    if workers < 1:
        raise DrlrError(f"collector.num_workers must be >= 1, got {workers}")
    fpb = int(common["frames_per_batch"])
    if fpb % workers:
        raise DrlrError(
            f"collector.frames_per_batch={fpb} does not split evenly across "
            f"collector.num_workers={workers}: use a multiple of {workers}"
        )
    _set_connect_timeout(float(collector_cfg.get("connect_timeout", 300)))
    num_cpus = collector_cfg.get("num_cpus")
    init = {
        "address": collector_cfg.get("address"),
        "include_dashboard": False,
        "log_to_driver": False,
    }
    if init["address"] is None:  # a local cluster of num_cpus CPUs (null: all cores)
        init["num_cpus"] = None if num_cpus is None else int(num_cpus)
    collector = DrlrRayCollector(
        [env_fn] * workers,
        policy,
        frames_per_batch=fpb,
        total_frames=int(common["total_frames"]),
        init_random_frames=int(common["init_random_frames"] or 0),
        collector_kwargs={"auto_register_policy_transforms": False},
        sync=True,
        ray_init_config=init,
        remote_configs={"num_cpus": float(collector_cfg.get("cpus_per_worker", 1)), "memory": None},
        verify_weights=bool(collector_cfg.get("verify_weights", False)),
    )
    collector.update_policy_weights_()  # the first sync (TorchRL warns when iterating before it)
    return collector
