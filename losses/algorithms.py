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

from collections.abc import Mapping
from functools import partial
from typing import Any

from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import Bounded
from torchrl.objectives import ValueEstimators

from drlr import DrlrError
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
from drlr.modules.standardize import Standardize
from drlr.selection import (
    METRICS,
    NEAREST_DEMOS,
    NONE,
    ActionSelector,
    InferenceMode,
    Selection,
    get_rule,
)


def _check_rule_context(algo_cfg: Mapping[str, Any], ctx: BuildContext, rule: str) -> None:
    """A rule's reference policy and demo states are there, or one line says which is missing."""
    if get_rule(rule).side != NONE and ctx.reference is None:
        raise DrlrError(
            f"algo {algo_cfg['name']!r} needs a reference policy: pass ref=... or ref_ckpt=..."
        )
    if get_rule(rule).needs_demo_states and ctx.demo_states is None:
        raise DrlrError(
            f"algo {algo_cfg['name']!r} (rule {rule!r}) needs demonstrations: pass demos=..."
        )


def bootstrap_rule(algo_cfg: Mapping[str, Any]) -> str:
    """The rule of the critic's bootstrap target: ``algo.bootstrap_rule``, else ``algo.rule``
    (the paper and the authors' code use one rule for acting and for the target)."""
    return algo_cfg.get("bootstrap_rule") or algo_cfg.get("rule", "none")


def _selection(algo_cfg: Mapping[str, Any], ctx: BuildContext) -> Selection:
    """The acting selector's :class:`~drlr.selection.Selection` (``rule`` = ``algo.rule``); the
    loss takes it with its own rule (:func:`_loss_selection`). Validates the context."""
    rule = algo_cfg.get("rule", "none")
    metric = algo_cfg.get("metric", "euclidean")
    if metric not in METRICS:
        raise DrlrError(f"unknown metric {metric!r}: choose one of {list(METRICS)}")
    for name in dict.fromkeys((rule, bootstrap_rule(algo_cfg))):
        _check_rule_context(algo_cfg, ctx, name)
    whitener = None
    uses_nearest = NEAREST_DEMOS in (get_rule(rule).side, get_rule(bootstrap_rule(algo_cfg)).side)
    if uses_nearest and metric == "mahalanobis":
        whitener = DemoGaussian(ctx.demo_states, algo_cfg.get("ridge", 1e-3)).whitener
    return Selection.from_config(algo_cfg, whitener).replace(rule=rule)


def _loss_selection(algo_cfg: Mapping[str, Any], sel: Selection) -> Selection:
    """The loss's selection: the acting one with the bootstrap's rule; with demo rows in the
    batch (``demo_batch_size`` > 0) the comparison reads those instead of drawing states."""
    use_batch_demos = algo_cfg.get("demo_batch_size", 0) > 0
    return sel.replace(
        rule=bootstrap_rule(algo_cfg),
        compare_batch_size=0 if use_batch_demos else sel.compare_batch_size,
    )


def _loss_reference(algo_cfg: Mapping[str, Any], ctx: BuildContext):
    """The reference policy the loss holds: where its bootstrap rule or the acting rule uses one."""
    rules = (algo_cfg.get("rule", "none"), bootstrap_rule(algo_cfg))
    return ctx.reference if any(get_rule(r).side != NONE for r in rules) else None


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
    algo_cfg, loss, rl_policy, actor, ctx, sel
) -> tuple[TensorDictModuleBase, TensorDictModuleBase, dict[str, TensorDictModuleBase]]:
    """Exploration policy, the RL policy evaluated alone, and every policy evaluation runs.

    Every method is evaluated by the same protocol (:func:`drlr.run.evaluation.evaluate_policies`):
    ``rl`` (pi's deterministic action: what is deployed) and, with a reference policy, ``hybrid``
    (the selector under deterministic exploration, which adds no noise: IBRL's evaluation).
    """
    if get_rule(sel.rule).side == NONE:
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


def _beyond_paper(algo_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The loss options beyond the paper (absent keys: off, as in the paper)."""
    demos_in_critic = bool(algo_cfg.get("demos_in_critic", False))
    if demos_in_critic and not algo_cfg.get("demo_batch_size", 0):
        raise DrlrError(
            f"algo {algo_cfg['name']!r}: demos_in_critic needs demo rows in the batch: set demo_batch_size > 0"
        )
    return {
        "demos_in_critic": demos_in_critic,
        "bc_weight": float(algo_cfg.get("bc_weight", 0.0)),
        "bc_anneal": algo_cfg.get("bc_anneal", "none"),
    }


def _with_bc(groups: dict[str, OptimizerGroup], loss, algo_cfg) -> dict[str, OptimizerGroup]:
    """The actor optimiser also steps on ``loss_bc`` when the loss computes it; the actor terms'
    options (``bc_filter``, ``q_normalize``, ``bc_target``) are set on the loss."""
    loss.configure_actor_terms(
        algo_cfg.get("bc_filter") or "q",
        float(algo_cfg.get("q_normalize") or 0.0),
        algo_cfg.get("bc_target") or "reference",
    )
    if loss.bc_weight > 0:
        groups["actor"].loss_keys = [*groups["actor"].loss_keys, "loss_bc"]
    return groups


OBS_NORMS = ("none", "demo")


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


def _sac_family(
    name: str, algo_cfg, obs_dim: int, action_spec: Bounded, ctx: BuildContext
) -> Algorithm:
    """DRLRLoss-based methods (drlr, ibrl_sac, rlpd)."""
    sel = _selection(algo_cfg, ctx)
    act_dim = action_spec.shape[-1]
    actor = make_sac_actor(
        obs_dim,
        action_spec,
        net_config(algo_cfg.get("actor_net")),
        _actor_input(algo_cfg, obs_dim, ctx),
    )
    alpha, fixed = resolve_entropy(algo_cfg, ctx.task_defaults)
    loss = DRLRLoss(
        actor,
        _critics(algo_cfg, obs_dim, act_dim, 2),
        _loss_reference(algo_cfg, ctx),
        demo_states=ctx.demo_states,
        demos_in_loss=algo_cfg.get("demos_in_loss", False),
        actor_q_reduction=algo_cfg.get("actor_q_reduction", "min"),
        loss_function=algo_cfg.get("loss_function", "l2"),
        alpha_init=alpha,
        fixed_alpha=fixed,
        target_entropy=_target_entropy(algo_cfg, act_dim),
        action_spec=action_spec,
        selection=_loss_selection(algo_cfg, sel),
        **_beyond_paper(algo_cfg),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=algo_cfg["gamma"])
    updater = FusedSoftUpdate(loss, tau=algo_cfg["tau"])  # before the selector reads the targets
    exploration, evaluation, eval_policies = _policies(algo_cfg, loss, actor, actor, ctx, sel)
    return Algorithm(
        name=name,
        loss=loss,
        exploration_policy=exploration,
        eval_policy=evaluation,
        optimizers=_critic_warmup(
            _with_bc(
                sac_optimizers(loss, algo_cfg, algo_cfg.get("actor_update_interval", 1)),
                loss,
                algo_cfg,
            ),
            algo_cfg,
        ),
        tau=algo_cfg["tau"],
        reads_demo_rows=True,  # the loss weights demo rows itself (no boolean indexing)
        extras={"demo_gaussian": _demo_gaussian(algo_cfg, ctx), "eval_policies": eval_policies},
        target_updater=updater,
    )


def _td3_family(
    name: str, algo_cfg, obs_dim: int, action_spec: Bounded, ctx: BuildContext
) -> Algorithm:
    """IBRLLoss-based methods (ibrl, drlr_td3)."""
    sel = _selection(algo_cfg, ctx)
    act_dim = action_spec.shape[-1]
    actor = make_deterministic_actor(
        obs_dim,
        action_spec,
        net_config(algo_cfg.get("actor_net")),
        _actor_input(algo_cfg, obs_dim, ctx),
    )
    loss = IBRLLoss(
        actor,
        _critics(algo_cfg, obs_dim, act_dim, 5),
        _loss_reference(algo_cfg, ctx),
        demo_states=ctx.demo_states,
        demos_in_loss=algo_cfg.get("demos_in_loss", True),
        actor_q_reduction=algo_cfg.get("actor_q_reduction", "min"),
        action_spec=action_spec,
        policy_noise=algo_cfg["policy_noise"],
        noise_clip=algo_cfg["noise_clip"],
        loss_function=algo_cfg.get("loss_function", "l2"),
        selection=_loss_selection(algo_cfg, sel),
        **_beyond_paper(algo_cfg),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=algo_cfg["gamma"])
    updater = FusedSoftUpdate(loss, tau=algo_cfg["tau"])  # before the selector reads the targets
    noise = gaussian_exploration(action_spec, algo_cfg["exploration_std"])
    acting = InferenceMode(actor) if net_config(algo_cfg.get("actor_net")).dropout else actor
    exploration, evaluation, eval_policies = _policies(
        algo_cfg, loss, TensorDictSequential(acting, noise), acting, ctx, sel
    )
    interval = algo_cfg.get("actor_update_interval", 2)
    return Algorithm(
        name=name,
        loss=loss,
        exploration_policy=exploration,
        eval_policy=evaluation,
        optimizers=_critic_warmup(
            _with_bc(actor_critic_optimizers(loss, algo_cfg, interval), loss, algo_cfg), algo_cfg
        ),
        tau=algo_cfg["tau"],
        reads_demo_rows=True,  # the loss weights demo rows itself (no boolean indexing)
        extras={"demo_gaussian": _demo_gaussian(algo_cfg, ctx), "eval_policies": eval_policies},
        target_updater=updater,
    )


# Every method is one of the two loss families; what tells them apart is its algo config
# (configs/algo/<name>.yaml): the rule, the ensemble, the demo rows, UTD (see the module docstring).
FAMILIES = {
    "sac": _sac_family,  # TorchRL's SAC maths, twin critics, no demos
    "drlr": _sac_family,  # Ours_SAC: the paper's rule in the bootstrap and while acting
    "drlr_qfilter": _sac_family,  # beyond the paper: drlr + Q-filtered BC + demo rows in the critic
    "drlr_plus": _sac_family,  # beyond the paper: drlr with pi started at mu and kept near it (study 6)
    "ibrl_sac": _sac_family,  # IBRL_SAC: IBRL's per-sample rule
    "rlpd": _sac_family,  # 50/50 demo/online batches, LayerNorm ensemble, no reference
    "td3": _td3_family,  # TorchRL's TD3 maths, Gaussian exploration, no demos
    "ibrl": _td3_family,  # IBRL_TD3: RED-Q ensemble, IBRL's rule
    "drlr_td3": _td3_family,  # Ours_TD3: IBRL's TD3 settings, DRLR's rule
}
for _name, _family in FAMILIES.items():
    register_algorithm(_name)(partial(_family, _name))
