"""The action-selection rules of DRLR and IBRL as pure tensor functions, shared by acting and
bootstrapping.

The rules decide, for each state at hand, whether the reference policy mu (BC or TD3+BC) or the RL
policy pi proposes the action. Every rule compares target-critic values Q' (min over the twin
heads, or over a random pair of an ensemble: :func:`min_over_heads`):

- ``drlr``: the paper's rule (eq. action_seclect), one decision for the whole batch::

      a*(s) = mu(s) if mean_j Q'(s'_j, mu(s'_j)) > mean_i Q'(s_i, pi(s_i)) else pi(s)

  with s'_j demo states and s_i the states at hand (replay next-states, or the envs' current states).
- ``drlr_per_sample``: ablation; each state compares its own Q'(s_i, pi(s_i)) with the demo mean.
- ``drlr_nearest``: the paper's future work; each state compares Q'(s_i, pi(s_i)) with the mean of
  Q'(s'_k, mu(s'_k)) over its k nearest demo states (Euclidean, or Mahalanobis after whitening).
- ``ibrl``: IBRL's per-sample argmax of Q'(s_i, mu(s_i)) against Q'(s_i, pi(s_i)).
- ``ibrl_soft``: IBRL's Boltzmann choice, P(mu) = softmax(beta * [Q'_pi, Q'_mu])[mu]; greedy when
  acting deterministically.
- ``none``: always the RL policy (plain SAC / TD3).

Each rule is a pure tensor function registered in :mod:`drlr.selection.registry` (with the
reference side it compares against); :func:`select_reference` dispatches to it,
:class:`~drlr.selection.selector.ActionSelector` applies it while acting and the losses
(:mod:`drlr.losses`) in the bootstrap.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from drlr.modules.critic_ensemble import stacked_critic
from drlr.selection.registry import (
    DEMO_MEAN,
    NEAREST_DEMOS,
    NONE,
    STATE,
    Rule,
    get_rule,
    register_rule,
)

METRICS = ("euclidean", "mahalanobis")


def check_rule(rule: str) -> str:
    """Return ``rule`` if it is registered, else raise a one-line :class:`DrlrError`."""
    return get_rule(rule).name


def online_weight(
    tensordict: TensorDictBase, is_demo_key="is_demo", index_key="index"
) -> torch.Tensor | None:
    """1.0 on online rows, 0.0 on demo rows of a mixed batch (``[B]``); None without ``is_demo``.

    A demo row is a row drawn from the demo storage: ``is_demo`` True and, when the batch carries
    replay indices, ``index < 0``. Demo transitions copied into the online replay (the authors'
    prefill) have a replay index and count as online rows: the critics train on them.
    """
    is_demo = tensordict.get(is_demo_key, None)
    if is_demo is None:
        return None
    demo = is_demo.reshape(tensordict.shape)
    index = tensordict.get(index_key, None)
    if index is not None:
        demo = demo & (index.reshape(tensordict.shape) < 0)
    return (~demo).float()


def masked_mean(x: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
    """Mean of ``x`` ([M]) weighted by ``weight`` ([M], 0/1 masks included); no host sync."""
    if weight is None:
        return x.mean()
    weight = weight.to(x.dtype)
    return (x * weight).sum() / weight.sum().clamp_min(1e-8)


def min_over_heads(
    q: torch.Tensor, num_min: int = 2, heads: torch.Tensor | None = None
) -> torch.Tensor:
    """Target value of a critic ensemble: min over all heads when there are at most ``num_min``,
    else min over ``heads`` (indices) or a random subset of ``num_min`` heads (RED-Q / RLPD / IBRL).

    ``q`` is ``[N, ...]``; the result drops the head dimension.
    """
    n = q.shape[0]
    if heads is None and n > num_min:
        heads = random_heads(n, num_min, q.device)
    if heads is not None:
        q = q.index_select(0, heads)
    return q.min(0)[0]


def random_heads(
    n: int, num_min: int = 2, device: torch.device | str | None = None
) -> torch.Tensor | None:
    """Indices of ``num_min`` distinct heads out of ``n`` (None when all heads are used)."""
    if n <= num_min:
        return None
    return torch.randperm(n, device=device)[:num_min]


def select_reference(
    rule: str,
    q_rl: torch.Tensor,
    q_ref: torch.Tensor | None,
    *,
    rl_weight: torch.Tensor | None = None,
    ref_weight: torch.Tensor | None = None,
    beta: float = 10.0,
    greedy: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Which states take the reference action, and the reference value each was compared with.

    Args:
        rule: a registered rule (:func:`drlr.selection.registry.rule_names`).
        q_rl: Q'(s_i, pi(s_i)) for the states at hand, ``[B]``.
        q_ref: the rule's reference side: ``demo_mean`` (``drlr``, ``drlr_per_sample``):
            Q'(s'_j, mu(s'_j)) on demo states ``[M]``; ``nearest_demos`` (``drlr_nearest``): on each
            state's k nearest demo states ``[B, k]``; ``state`` (``ibrl``, ``ibrl_soft``):
            Q'(s_i, mu(s_i)) ``[B]``; ``none``: ignored.
        rl_weight: ``[B]`` weights of the states at hand in the ``drlr`` batch mean (0 excludes a
            row, e.g. demo rows of a mixed batch); None = all rows.
        ref_weight: ``[M]`` weights of the demo states in the demo mean; None = all.
        beta: Boltzmann inverse temperature of ``ibrl_soft`` (IBRL: 10 for state tasks).
        greedy: ``ibrl_soft`` takes the argmax instead of sampling (deterministic acting).

    Returns:
        ``(use_ref [B] bool, q_ref_cmp [B])``: the choice and the reference value it compared.
    """
    choose = get_rule(rule).choose
    return choose(q_rl, q_ref, rl_weight=rl_weight, ref_weight=ref_weight, beta=beta, greedy=greedy)


def _never(q_rl, q_ref, **_):
    """``none``: always the RL policy."""
    return torch.zeros_like(q_rl, dtype=torch.bool), torch.full_like(q_rl, float("nan"))


def _batch_mean(q_rl, q_ref, *, rl_weight=None, ref_weight=None, **_):
    """``drlr`` (eq. action_seclect): mean demo value against the batch's mean Q'(s_i, pi(s_i))."""
    ref = masked_mean(q_ref.reshape(-1), ref_weight).expand_as(q_rl)
    return ref > masked_mean(q_rl, rl_weight).expand_as(q_rl), ref


def _per_sample_demo_mean(q_rl, q_ref, *, ref_weight=None, **_):
    """``drlr_per_sample``: the mean demo value against each state's own Q'(s_i, pi(s_i))."""
    ref = masked_mean(q_ref.reshape(-1), ref_weight).expand_as(q_rl)
    return ref > q_rl, ref


def _nearest_mean(q_rl, q_ref, **_):
    """``drlr_nearest``: the mean value of each state's nearest demo states, ``[B, k] -> [B]``."""
    ref = q_ref.mean(-1)
    return ref > q_rl, ref


def _argmax(q_rl, q_ref, **_):
    """``ibrl``: per state, mu's action where Q'(s_i, mu(s_i)) > Q'(s_i, pi(s_i))."""
    return q_ref > q_rl, q_ref


def _boltzmann(q_rl, q_ref, *, beta=10.0, greedy=False, **_):
    """``ibrl_soft``: P(mu) = softmax over {pi, mu} of beta * Q'; the argmax when ``greedy``."""
    if greedy:
        return q_ref > q_rl, q_ref
    p_ref = torch.sigmoid(beta * (q_ref - q_rl))
    return torch.bernoulli(p_ref).bool(), q_ref


for _rule in (
    Rule("drlr", DEMO_MEAN, _batch_mean, ("compare_batch_size",), exportable=True),
    Rule("drlr_per_sample", DEMO_MEAN, _per_sample_demo_mean, ("compare_batch_size",), True),
    Rule("drlr_nearest", NEAREST_DEMOS, _nearest_mean, ("k", "metric", "ridge")),
    Rule("ibrl", STATE, _argmax, exportable=True),
    Rule("ibrl_soft", STATE, _boltzmann, ("beta",), exportable=True),
    Rule("none", NONE, _never),
):
    register_rule(_rule)


def critic_values(
    critic: nn.Module,
    params: TensorDictBase,
    obs_td: TensorDictBase,
    action: torch.Tensor,
    action_key="action",
) -> torch.Tensor:
    """Q of every ensemble member: ``[N, *batch]``.

    Batched matmuls over the stacked ``params`` where the critic's structure allows
    (:func:`drlr.modules.critic_ensemble.stacked_critic`), else ``vmap`` over parameter swaps.
    """
    if stacked_critic(critic) is not None:
        return ensemble_q(critic, params, obs_td.get("observation"), action)
    td = obs_td.copy()
    td.set(action_key, action)

    def one(td_, p):
        with p.to_module(critic):
            return critic(td_).get("state_action_value")

    return torch.vmap(one, (None, 0), randomness="different")(td, params).squeeze(-1)


def ensemble_q(
    critic: nn.Module,
    params: TensorDictBase,
    obs: torch.Tensor,
    action: torch.Tensor,
    obs_key="observation",
) -> torch.Tensor:
    """:func:`critic_values` from the observation tensor: ``[N, *batch]``, no TensorDict built
    when the critic's structure allows batched matmuls."""
    stacked = stacked_critic(critic)
    if stacked is None:
        return critic_values(critic, params, TensorDict({obs_key: obs}, obs.shape[:-1]), action)
    batch = obs.shape[:-1]
    q = stacked(params, obs.reshape(-1, obs.shape[-1]), action.reshape(-1, action.shape[-1]))
    return q.reshape(q.shape[0], *batch)
