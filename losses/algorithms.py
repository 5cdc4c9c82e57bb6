"""Builders of the methods: ``sac``, ``td3``, ``drlr``, ``drlr_td3``, ``ibrl``, ``ibrl_sac``, ``rlpd``.

Each builder reads its ``algo`` config (``configs/algo/<name>.yaml``, every key commented there) and
the :class:`~drlr.losses.factory.BuildContext` (reference policy, demo states, task defaults):

- ``sac`` / ``td3``: :class:`DRLRLoss` / :class:`IBRLLoss` with no selection rule: TorchRL's SAC and
  TD3 losses, with drlr's batched critic ensemble (:mod:`drlr.modules.critic_ensemble`);
- ``drlr``: :class:`DRLRLoss` (SAC) with the paper's rule in the bootstrap and while acting (Ours_SAC);
- ``ibrl_sac``: the same SAC loss with IBRL's per-sample rule (IBRL_SAC);
- ``drlr_td3``: :class:`IBRLLoss` (TD3, RED-Q ensemble) with DRLR's rule (Ours_TD3);
- ``ibrl``: :class:`IBRLLoss` with IBRL's rule (IBRL_TD3);
- ``rlpd``: :class:`DRLRLoss` with no selection, 50/50 demo/online batches trained on, N LayerNorm
  critics, target min over a random pair, actor on the mean of all critics.

The selection keys (``rule``, ``beta``, ``k``, ``metric``, ``compare_batch_size``)
configure both the loss and the acting :class:`~drlr.selection.ActionSelector`.

Beyond the paper (``docs/beyond-the-paper.md``; every key off by default, so ``algo=drlr`` is the
paper's method): ``bc_weight`` / ``bc_anneal`` (Q-filtered behaviour cloning, Nair et al. 2018,
the ``loss_bc`` term of the actor optimiser) and ``demos_in_critic`` (RLPD's symmetric sampling for
the critic) on both families; ``drlr_qfilter`` is DRLR with both.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any

from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import Bounded
from torchrl.objectives import ValueEstimators

from drlr import DrlrError
from drlr.config.loss_options import LossOptions
from drlr.diagnostics import DemoGaussian
from drlr.losses.drlr import DRLRLoss
from drlr.losses.factory import (
    Algorithm,
    BuildContext,
    OptimizerGroup,
    actor_critic_optimizers,
    gaussian_exploration,
    net_config,
    register_algorithm,
    resolve_entropy,
    sac_optimizers,
)
from drlr.losses.ibrl import IBRLLoss
from drlr.losses.target_update import FusedSoftUpdate
from drlr.modules.nets import make_critic, make_deterministic_actor, make_sac_actor
from drlr.modules.standardize import OBS_NORMS, Standardize
from drlr.selection import (
    METRICS,
    NEAREST_DEMOS,
    ActionSelector,
    InferenceMode,
    Selection,
)


def _check_rule_context(algo_cfg: Mapping[str, Any], ctx: BuildContext, sel: Selection) -> None:
    """A rule's reference policy and demo states are there, or one line says which is missing."""
    if sel.selects and ctx.reference is None:
        raise DrlrError(
            f"algo {algo_cfg['name']!r} needs a reference policy: pass ref=... or ref_ckpt=..."
        )
    if sel.needs_demo_states and ctx.demo_states is None:
        raise DrlrError(
            f"algo {algo_cfg['name']!r} (rule {sel.rule!r}) needs demonstrations: pass demos=..."
        )


def bootstrap_rule(algo_cfg: Mapping[str, Any]) -> str:
    """The rule of the critic's bootstrap target: ``algo.bootstrap_rule``, else ``algo.rule``
    (the paper and the authors' code use one rule for acting and for the target)."""
    return algo_cfg.get("bootstrap_rule") or algo_cfg.get("rule", "none")


def _selections(algo_cfg: Mapping[str, Any], ctx: BuildContext) -> tuple[Selection, Selection]:
    """The acting selector's :class:`~drlr.selection.Selection` (``algo.rule``) and the loss's:
    the same settings with the bootstrap's rule (:func:`bootstrap_rule`), and, with demo rows in
    the batch (``demo_batch_size`` > 0), the comparison reading those instead of drawing states.
    Validates the context of both."""
    metric = algo_cfg.get("metric", "euclidean")
    if metric not in METRICS:
        raise DrlrError(f"unknown metric {metric!r}: choose one of {list(METRICS)}")
    acting = Selection.from_config(algo_cfg).replace(rule=algo_cfg.get("rule", "none"))
    use_batch_demos = algo_cfg.get("demo_batch_size", 0) > 0
    loss = acting.replace(
        rule=bootstrap_rule(algo_cfg),
        compare_batch_size=0 if use_batch_demos else acting.compare_batch_size,
    )
    for sel in (acting, loss):
        _check_rule_context(algo_cfg, ctx, sel)
    if metric == "mahalanobis" and NEAREST_DEMOS in (acting.side, loss.side):
        whitener = DemoGaussian(ctx.demo_states, algo_cfg.get("ridge", 1e-3)).whitener
        acting, loss = acting.replace(whitener=whitener), loss.replace(whitener=whitener)
    return acting, loss


def _demo_gaussian(algo_cfg: Mapping[str, Any], ctx: BuildContext) -> DemoGaussian | None:
    if ctx.demo_states is None or ctx.demo_states.shape[0] < 2:
        return None
    return DemoGaussian(ctx.demo_states, algo_cfg.get("ridge", 1e-3))


def _critics(algo_cfg: Mapping[str, Any], obs_dim: int, act_dim: int, default_n: int) -> list:
    """Independently initialised critics (TorchRL stacks a list as-is, no re-sampling)."""
    n = algo_cfg.get("num_qvalue_nets", default_n)
    cfg = net_config(algo_cfg.get("critic_net"))
    return [make_critic(obs_dim, act_dim, cfg) for _ in range(n)]


def _policies(
    loss, rl_policy, actor, ctx, sel
) -> tuple[TensorDictModuleBase, TensorDictModuleBase, dict[str, TensorDictModuleBase]]:
    """Exploration policy, the RL policy evaluated alone, and every policy evaluation runs.

    Every method is evaluated by the same protocol (:func:`drlr.run.evaluation.evaluate_policies`):
    ``rl`` (pi's deterministic action: what is deployed) and, with a reference policy, ``hybrid``
    (the selector under deterministic exploration, which adds no noise: IBRL's evaluation).
    """
    if not sel.selects:
        return rl_policy, actor, {"rl": actor}
    selector = ActionSelector(
        rl_policy,
        ctx.reference,
        loss.qvalue_network,
        loss.target_qvalue_network_params,
        ctx.demo_states,
        selection=sel,
    )
    selector.refresh_demo_value()
    return selector, actor, {"rl": actor, "hybrid": selector}


def _loss_options(algo_cfg: Mapping[str, Any]) -> LossOptions:
    """The loss's :class:`~drlr.config.loss_options.LossOptions`, read from the algo config."""
    options = LossOptions.from_config(algo_cfg)
    if options.demos_in_critic and not algo_cfg.get("demo_batch_size", 0):
        raise DrlrError(
            f"algo {algo_cfg['name']!r}: demos_in_critic needs demo rows in the batch: set demo_batch_size > 0"
        )
    return options


def _bc_in_actor_step(groups: dict[str, OptimizerGroup], loss) -> dict[str, OptimizerGroup]:
    """The actor optimiser also steps on ``loss_bc`` when the loss computes it."""
    if loss.options.bc_weight > 0:
        groups["actor"].loss_keys = [*groups["actor"].loss_keys, "loss_bc"]
    return groups


def _actor_input(algo_cfg: Mapping[str, Any], obs_dim: int, ctx: BuildContext):
    """pi's first layer: ``algo.obs_norm: demo`` standardises its input with the demo states'
    mean and std, as mu's (:mod:`drlr.modules.standardize`); ``none`` (default): raw states."""
    norm = algo_cfg.get("obs_norm") or "none"
    if norm not in OBS_NORMS:
        raise DrlrError(f"unknown algo.obs_norm {norm!r}: choose one of {OBS_NORMS}")
    if norm == "none":
        return None
    if ctx.demo_states is None:
        raise DrlrError(
            f"algo.obs_norm=demo standardises with the demo states, and algo "
            f"{algo_cfg['name']!r} loads none: pass demos.path=<dataset> or use obs_norm=none"
        )
    return Standardize(obs_dim).fit(ctx.demo_states)


def _critic_warmup(groups: dict[str, OptimizerGroup], algo_cfg) -> dict[str, OptimizerGroup]:
    """``algo.critic_warmup_steps`` N: the first N gradient steps train the critic alone; the
    actor (and temperature) optimisers start at step N. 0 (default): from the first step."""
    start = int(algo_cfg.get("critic_warmup_steps") or 0)
    for name, group in groups.items():
        if name != "critic":
            group.start = start
    return groups


def _target_entropy(algo_cfg: Mapping[str, Any], act_dim: int) -> float | str:
    value = algo_cfg.get("target_entropy", "auto")
    return -act_dim / 2 if value == "half" else value


@dataclass(frozen=True)
class Family:
    """What tells the two loss families apart when a method is built (:func:`build_method`).

    Attributes:
        loss: the loss class (:class:`DRLRLoss` or :class:`IBRLLoss`).
        make_actor: pi's network builder ``(obs_dim, action_spec, net_config, first_layer)``.
        critics: the default ensemble size (``algo.num_qvalue_nets`` overrides it).
        actor_update_interval: the default of ``algo.actor_update_interval``.
        loss_kwargs: the base loss's own keywords, ``(algo_cfg, act_dim, ctx) -> dict``.
        acting: ``(algo_cfg, actor, action_spec) -> (exploration, deterministic)``: pi as it acts
            in the collectors and as it is evaluated alone.
        optimizers: ``(loss, algo_cfg, actor_interval) -> {name: OptimizerGroup}``.
    """

    loss: type
    make_actor: Callable[..., TensorDictModuleBase]
    critics: int
    actor_update_interval: int
    loss_kwargs: Callable[[Mapping[str, Any], int, BuildContext], dict[str, Any]]
    acting: Callable[..., tuple[TensorDictModuleBase, TensorDictModuleBase]]
    optimizers: Callable[..., dict[str, OptimizerGroup]]


def _sac_loss_kwargs(algo_cfg, act_dim: int, ctx: BuildContext) -> dict[str, Any]:
    alpha, fixed = resolve_entropy(algo_cfg, ctx.task_defaults)
    return {
        "alpha_init": alpha,
        "fixed_alpha": fixed,
        "target_entropy": _target_entropy(algo_cfg, act_dim),
    }


def _td3_loss_kwargs(algo_cfg, act_dim: int, ctx: BuildContext) -> dict[str, Any]:
    return {"policy_noise": algo_cfg["policy_noise"], "noise_clip": algo_cfg["noise_clip"]}


def _sac_acting(algo_cfg, actor, action_spec):
    """SAC's actor samples while exploring and takes its mean when evaluated."""
    return actor, actor


def _td3_acting(algo_cfg, actor, action_spec):
    """TD3's actor with constant Gaussian noise while exploring (dropout off while acting)."""
    noise = gaussian_exploration(action_spec, algo_cfg["exploration_std"])
    acting = InferenceMode(actor) if net_config(algo_cfg.get("actor_net")).dropout else actor
    return TensorDictSequential(acting, noise), acting


SAC = Family(DRLRLoss, make_sac_actor, 2, 1, _sac_loss_kwargs, _sac_acting, sac_optimizers)
TD3 = Family(
    IBRLLoss,
    make_deterministic_actor,
    5,
    2,
    _td3_loss_kwargs,
    _td3_acting,
    actor_critic_optimizers,
)


def build_method(
    family: Family, name: str, algo_cfg, obs_dim: int, action_spec: Bounded, ctx: BuildContext
) -> Algorithm:
    """The method ``name`` of ``family`` from its algo config: pi, the critics, the loss with its
    :class:`~drlr.selection.Selection` and :class:`~drlr.config.loss_options.LossOptions`, the
    target updater, the acting and evaluated policies and the optimisers."""
    sel, loss_sel = _selections(algo_cfg, ctx)
    act_dim = action_spec.shape[-1]
    actor = family.make_actor(
        obs_dim,
        action_spec,
        net_config(algo_cfg.get("actor_net")),
        _actor_input(algo_cfg, obs_dim, ctx),
    )
    loss = family.loss(
        actor,
        _critics(algo_cfg, obs_dim, act_dim, family.critics),
        ctx.reference if sel.selects or loss_sel.selects else None,
        demo_states=ctx.demo_states,
        selection=loss_sel,
        options=_loss_options(algo_cfg),
        action_spec=action_spec,
        loss_function=algo_cfg.get("loss_function", "l2"),
        **family.loss_kwargs(algo_cfg, act_dim, ctx),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=algo_cfg["gamma"])
    updater = FusedSoftUpdate(loss, tau=algo_cfg["tau"])  # before the selector reads the targets
    rl_policy, acting = family.acting(algo_cfg, actor, action_spec)
    exploration, evaluation, eval_policies = _policies(loss, rl_policy, acting, ctx, sel)
    interval = algo_cfg.get("actor_update_interval", family.actor_update_interval)
    groups = _bc_in_actor_step(family.optimizers(loss, algo_cfg, interval), loss)
    return Algorithm(
        name=name,
        loss=loss,
        exploration_policy=exploration,
        eval_policy=evaluation,
        optimizers=_critic_warmup(groups, algo_cfg),
        tau=algo_cfg["tau"],
        reads_demo_rows=True,  # the loss weights demo rows itself (no boolean indexing)
        extras={"demo_gaussian": _demo_gaussian(algo_cfg, ctx), "eval_policies": eval_policies},
        target_updater=updater,
    )


# Every method is one of the two loss families; what tells them apart is its algo config
# (configs/algo/<name>.yaml): the rule, the ensemble, the demo rows, UTD (see the module docstring).
FAMILIES = {
    "sac": SAC,  # TorchRL's SAC maths, twin critics, no demos
    "drlr": SAC,  # Ours_SAC: the paper's rule in the bootstrap and while acting
    "drlr_qfilter": SAC,  # beyond the paper: drlr + Q-filtered BC + demo rows in the critic
    "drlr_plus": SAC,  # beyond the paper: drlr with pi started at mu and kept near it (study 6)
    "ibrl_sac": SAC,  # IBRL_SAC: IBRL's per-sample rule
    "rlpd": SAC,  # 50/50 demo/online batches, LayerNorm ensemble, no reference
    "td3": TD3,  # TorchRL's TD3 maths, Gaussian exploration, no demos
    "ibrl": TD3,  # IBRL_TD3: RED-Q ensemble, IBRL's rule
    "drlr_td3": TD3,  # Ours_TD3: IBRL's TD3 settings, DRLR's rule
}
for _name, _family in FAMILIES.items():
    register_algorithm(_name)(partial(build_method, _family, _name))
