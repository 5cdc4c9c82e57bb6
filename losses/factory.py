"""Build an algorithm (loss, policies, optimisers) from an ``algo`` config.

An :class:`Algorithm` is everything the trainer needs from a method:

- ``loss``: a TorchRL ``LossModule`` whose forward returns ``loss_*`` entries (and writes the
  ``td_error`` priority into the batch);
- ``exploration_policy``: what acts in the collector workers (the SAC actor, the TD3 actor with
  Gaussian noise, or an action selector that also holds the reference policy and target critic);
- ``eval_policy``: the RL policy alone under deterministic exploration (what is deployed); every
  policy evaluation runs is in ``extras["eval_policies"]`` (``rl``, and ``hybrid`` with a reference);
- ``optimizers``: one :class:`OptimizerGroup` per set of loss terms, each stepped every
  ``interval`` gradient steps (TD3-style delayed actor updates);
- ``tau``: the target networks' soft-update rate, applied after every gradient step by
  ``target_updater`` (TorchRL's ``SoftUpdate``; built from ``tau`` unless a builder made it first,
  which it must before reading the loss's target parameters);
- ``reads_demo_rows``: the loss consumes the demo rows of the batch itself (DRLR's comparison);
  otherwise the trainer feeds it the online rows only, unless ``algo.demos_in_loss`` is set.

An algo config that needs a reference policy sets ``uses_reference: true``; the trainer then loads or
trains one before building and passes it in :class:`BuildContext`.

``make_algorithm(algo_cfg, obs_dim, action_spec, ...)`` dispatches on ``algo_cfg.name``; the
registry :data:`ALGORITHMS` maps a name to a builder ``builder(algo_cfg, obs_dim, action_spec, ctx)``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Bounded
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import LossModule, SACLoss, SoftUpdate

from drlr import DrlrError
from drlr.modules.nets import NetConfig


@dataclass
class OptimizerGroup:
    """An optimiser over some parameters, driven by some loss terms every ``interval`` steps,
    from gradient step ``start`` on (a critic warm-up holds the actor's groups back)."""

    optimizer: torch.optim.Optimizer
    loss_keys: Sequence[str]
    interval: int = 1
    start: int = 0

    def steps_at(self, step: int) -> bool:
        """Whether this group's optimiser steps at gradient step ``step`` (counted from 0)."""
        return step >= self.start and step % self.interval == 0

    @property
    def params(self) -> list[torch.Tensor]:
        return [p for g in self.optimizer.param_groups for p in g["params"]]


@dataclass
class Algorithm:
    """The parts of a method that the trainer composes (see the module docstring)."""

    name: str
    loss: LossModule
    exploration_policy: TensorDictModuleBase
    eval_policy: TensorDictModuleBase
    optimizers: dict[str, OptimizerGroup]
    tau: float
    reads_demo_rows: bool = False
    extras: dict[str, Any] = field(default_factory=dict)
    target_updater: SoftUpdate | None = None

    def __post_init__(self) -> None:
        if self.target_updater is None:
            self.target_updater = SoftUpdate(self.loss, tau=self.tau)


@dataclass
class BuildContext:
    """Task-dependent inputs of a builder.

    Attributes:
        task_defaults: the env config's ``task_defaults`` (replay capacity, entropy settings).
        demo_states: observations of the demo storage ``[N, obs_dim]`` (DRLR's comparison states).
        reference: the frozen reference policy mu (BC or TD3+BC), or None.
    """

    task_defaults: Mapping[str, Any] = field(default_factory=dict)
    demo_states: torch.Tensor | None = None
    reference: TensorDictModuleBase | None = None


Builder = Callable[[Mapping[str, Any], int, Bounded, BuildContext], Algorithm]
ALGORITHMS: dict[str, Builder] = {}


def register_algorithm(name: str) -> Callable[[Builder], Builder]:
    """Decorator adding a builder to :data:`ALGORITHMS`."""

    def wrap(builder: Builder) -> Builder:
        ALGORITHMS[name] = builder
        return builder

    return wrap


def make_algorithm(
    algo_cfg: Mapping[str, Any], obs_dim: int, action_spec: Bounded, ctx: BuildContext | None = None
) -> Algorithm:
    """Build the algorithm named by ``algo_cfg["name"]``."""
    name = algo_cfg["name"]
    if name not in ALGORITHMS:
        raise DrlrError(f"unknown algorithm {name!r}: choose one of {sorted(ALGORITHMS)}")
    return ALGORITHMS[name](algo_cfg, obs_dim, action_spec, ctx or BuildContext())


def net_config(cfg: Mapping[str, Any] | None) -> NetConfig:
    """A :class:`NetConfig` from a yaml mapping (missing keys take the defaults)."""
    cfg = dict(cfg or {})
    if "hidden" in cfg:
        cfg["hidden"] = tuple(cfg["hidden"])
    return NetConfig(**cfg)


def resolve_entropy(
    algo_cfg: Mapping[str, Any], task_defaults: Mapping[str, Any]
) -> tuple[float, bool]:
    """Initial entropy temperature and whether it is fixed: the algo's value, else the task's, else SAC's."""
    alpha = algo_cfg.get("alpha_init")
    fixed = algo_cfg.get("fixed_alpha")
    alpha = task_defaults.get("alpha_init", 1.0) if alpha is None else alpha
    fixed = task_defaults.get("fixed_alpha", False) if fixed is None else fixed
    return float(alpha), bool(fixed)


def _adam(params: Any, lr: float) -> torch.optim.Optimizer:
    """Adam; the fused kernel where every parameter allows it (CPU: 0.27 ms against 0.67 ms per
    step of a twin 256-256 critic, same update rule up to floating-point rounding)."""
    params = list(params)
    fused = all(p.is_floating_point() and p.device.type in ("cpu", "cuda") for p in params)
    return torch.optim.Adam(params, lr=lr, fused=fused or None)


def _values(params: Any) -> list[torch.Tensor]:
    return list(params.flatten_keys().values())


def actor_critic_optimizers(
    loss: LossModule, algo_cfg: Mapping[str, Any], actor_interval: int = 1
) -> dict[str, OptimizerGroup]:
    """Critic optimiser (every step) and actor optimiser (every ``actor_interval`` steps)."""
    return {
        "critic": OptimizerGroup(
            _adam(_values(loss.qvalue_network_params), algo_cfg["critic_lr"]), ["loss_qvalue"]
        ),
        "actor": OptimizerGroup(
            _adam(_values(loss.actor_network_params), algo_cfg["actor_lr"]),
            ["loss_actor"],
            actor_interval,
        ),
    }


def sac_optimizers(
    loss: SACLoss, algo_cfg: Mapping[str, Any], actor_interval: int = 1
) -> dict[str, OptimizerGroup]:
    """Critic, actor and temperature optimisers of a SAC-family loss (separate learning rates)."""
    groups = actor_critic_optimizers(loss, algo_cfg, actor_interval)
    if not loss.fixed_alpha:
        groups["alpha"] = OptimizerGroup(
            _adam([loss.log_alpha], algo_cfg["alpha_lr"]), ["loss_alpha"], actor_interval
        )
    return groups


def gaussian_exploration(action_spec: Bounded, std: float) -> AdditiveGaussianModule:
    """TD3's constant-std Gaussian action noise (active only under random exploration)."""
    return AdditiveGaussianModule(
        spec=action_spec, sigma_init=std, sigma_end=std, annealing_num_steps=1
    )
