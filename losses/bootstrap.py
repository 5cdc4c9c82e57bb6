"""The mixed bootstrap target shared by :class:`~drlr.losses.DRLRLoss` and :class:`~drlr.losses.IBRLLoss`.

:class:`BootstrapSelectionMixin` turns a TorchRL SAC / TD3 loss into a selection loss:

- its constructor: the base loss's arguments, a frozen reference policy mu (a plain attribute:
  not a parameter of the loss, never trained, not in its ``state_dict``), the selection rule and
  its settings (:class:`~drlr.selection.Selection`), the demo states, and the loss's options
  (:class:`~drlr.config.loss_options.LossOptions`);
- the selection rule of :mod:`drlr.selection` applied at s_{t+1} (eq. target_est /
  target_est_sac): given the RL candidate a_rl(s_{t+1}) and mu(s_{t+1}), :meth:`_next_value`
  returns Q'(s_{t+1}, a*(s_{t+1})), and the ``drlr`` comparison reads Q'(s', mu(s')) on demo states;
- detached diagnostics of the last bootstrap (``bootstrap_*`` entries of the loss output).

The demo rows of a mixed batch are handled by :class:`~drlr.losses.demo_rows.DemoRowsMixin`, the
actor's terms beyond the paper by :class:`~drlr.losses.actor_terms.ActorTermsMixin`; both are
bases of this mixin. What the run layer reads from a loss is written down in
:class:`~drlr.losses.contract.SelectionLoss`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey

from drlr import DrlrError
from drlr.config.loss_options import LossOptions
from drlr.data.reference_actions import NEXT_REF_ACTION
from drlr.losses.actor_terms import ActorTermsMixin
from drlr.losses.demo_rows import DemoRowsMixin
from drlr.modules.critic_ensemble import stacked_critic
from drlr.selection import (
    DEMO_SIDES,
    NEAREST_DEMOS,
    NONE,
    NearestDemos,
    Selection,
    ensemble_q,
    masked_mean,
    min_over_heads,
    random_heads,
    reference_action,
    select_reference,
)

# TorchRL's vmapped critic calls (SACLoss, TD3Loss) and whether their tensordict is batched per critic.
_VMAP_CRITIC_CALLS = {
    "_vmap_qnetworkN0": False,
    "_vmap_qnetwork00": True,
    "_vmap_qvalue_network00": True,
}


@dataclass
class SelectionKeys:
    """The keys a selection loss adds to those of its TorchRL base loss.

    Attributes:
        is_demo (NestedKey): ``[B, 1]`` bool, True on demo transitions.
        index (NestedKey): replay index ``[B]``; rows with ``is_demo`` and ``index < 0`` are the
            demo rows of a mixed batch (prefilled demo transitions in replay count as online).
        observation (NestedKey): the state entry read by the reference policy and the critic.
    """

    is_demo: NestedKey = "is_demo"
    index: NestedKey = "index"
    observation: NestedKey = "observation"


class BootstrapSelectionMixin(DemoRowsMixin, ActorTermsMixin):
    """Selection of the bootstrap action for a TorchRL SAC / TD3 loss (see the module docstring).

    A loss class puts it before its TorchRL base (``class DRLRLoss(BootstrapSelectionMixin,
    SACLoss)``) and sets the class attributes below; the constructor is this mixin's.

    Args:
        actor_network, qvalue_network: the base loss's (a list of critics sets the ensemble size).
        reference: the frozen reference policy mu, or None (a rule that selects needs one).
        rule: shortcut for ``selection`` with this rule (default: ``default_rule``).
        selection: the rule and its settings (:class:`~drlr.selection.Selection`).
        demo_states: ``[N, obs_dim]`` demo states (``drlr_nearest``; the ``drlr`` comparison when
            the batch holds no demo rows).
        options: :class:`~drlr.config.loss_options.LossOptions` (default: the paper's method).
        **base_kwargs: the TorchRL base loss's keywords (``loss_function`` defaults to ``l2``).
    """

    default_rule = "drlr"  # the rule when neither ``rule`` nor ``selection`` is given
    demos_train_by_default = False  # LossOptions.demos_in_loss=None means this
    actor_q_reductions: Sequence[str] = ("min", "mean")  # the allowed LossOptions.actor_q_reduction

    def __init__(
        self,
        actor_network: TensorDictModuleBase,
        qvalue_network: TensorDictModuleBase | list[TensorDictModuleBase],
        reference: TensorDictModuleBase | None = None,
        *,
        rule: str | None = None,
        selection: Selection | None = None,
        demo_states: torch.Tensor | None = None,
        options: LossOptions | None = None,
        **base_kwargs: Any,
    ) -> None:
        misplaced = sorted(set(base_kwargs) & LossOptions.names())
        if misplaced:
            given = ", ".join(f"{k}={base_kwargs[k]!r}" for k in misplaced)
            raise DrlrError(
                f"{type(self).__name__}: {', '.join(misplaced)} are loss options: pass "
                f"options=LossOptions({given}) (drlr.config.loss_options)"
            )
        selection = Selection.of(selection, rule, default_rule=self.default_rule)
        options = options or LossOptions()
        if options.demos_in_loss is None:
            options = options.replace(demos_in_loss=self.demos_train_by_default)
        options.check(self.actor_q_reductions, has_rule=selection.selects)
        if isinstance(qvalue_network, list):
            base_kwargs["num_qvalue_nets"] = len(qvalue_network)
        base_kwargs.setdefault("loss_function", "l2")
        super().__init__(actor_network, qvalue_network, **base_kwargs)
        self.options = options
        self._init_selection(reference, selection, demo_states)

    def _make_vmap(self) -> None:
        """TorchRL's vmapped critic calls, replaced by batched matmuls where the critic allows.

        See :mod:`drlr.modules.critic_ensemble`: same function, same stacked parameters, no ``vmap``.
        """
        super()._make_vmap()
        stacked = stacked_critic(self.qvalue_network)
        if stacked is None:
            return
        for name, td_batched in _VMAP_CRITIC_CALLS.items():
            if hasattr(self, name):
                setattr(self, name, stacked.as_vmap(td_batched))

    def _set_in_keys(self) -> None:
        super()._set_in_keys()
        self._in_keys = list(dict.fromkeys([*self._in_keys, self.tensor_keys.is_demo]))

    def _init_selection(
        self,
        reference: TensorDictModuleBase | None,
        selection: Selection,
        demo_states: torch.Tensor | None,
    ) -> None:
        rule, side = selection.rule, selection.side
        if side != NONE and reference is None:
            raise DrlrError(f"selection rule {rule!r} needs a reference policy: train or load one")
        if side == NEAREST_DEMOS and demo_states is None:
            raise DrlrError(f"selection rule {rule!r} needs the demo states (demo_states=...)")
        if reference is not None:
            reference.requires_grad_(False)
        self.__dict__["reference"] = reference  # frozen, outside parameters() and state_dict()
        self.selection = selection
        self.rule, self.side, self.k, self.beta = rule, side, selection.k, selection.beta
        self.num_min, self.compare_batch_size = selection.num_min, selection.compare_batch_size
        demo = None if demo_states is None else demo_states.detach().clone()
        self.register_buffer("demo_states", demo, persistent=False)
        self.register_buffer("whitener", selection.whitener, persistent=False)
        self._nearest = NearestDemos()  # drlr_nearest's search and mu(demo states), cached
        self._last_bootstrap: dict[str, torch.Tensor] = {}
        # Set by the trainer's stepper on gradient steps whose actor (and temperature) optimiser
        # does not step (TD3's delayed actor, UTD > 1): the actor terms are then not computed.
        self.skip_actor_terms = False

    # -- target critic -----------------------------------------------------------------------------
    def _target_q_all(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q' of every target critic ``[N, B]``."""
        return ensemble_q(
            self.qvalue_network,
            self.target_qvalue_network_params,
            obs,
            action,
            self.tensor_keys.observation,
        )

    def _target_q(
        self, obs: torch.Tensor, action: torch.Tensor, heads: torch.Tensor | None
    ) -> torch.Tensor:
        """Q'(s, a): min over the twin heads, or over the random pair ``heads`` of an ensemble.

        Only the heads in ``heads`` are evaluated (RLPD's 10 critics: 2 of them, not 10 then a
        selection; the same numbers, each member's product is computed alone).
        """
        params = self.target_qvalue_network_params
        n = params.batch_size[0]
        if heads is None and n > self.num_min:
            heads = random_heads(n, self.num_min, obs.device)
        if heads is not None:
            params = params[heads]
        keys = self.tensor_keys
        return ensemble_q(self.qvalue_network, params, obs, action, keys.observation).min(0)[0]

    def _mu(self, obs: torch.Tensor) -> torch.Tensor:
        keys = self.tensor_keys
        return reference_action(self.reference, obs, keys.observation, keys.action)

    def _mu_next(self, tensordict: TensorDictBase, next_obs: torch.Tensor) -> torch.Tensor:
        """mu(s_{t+1}) of the rows: their stored ``("next", "ref_action")``
        (:mod:`drlr.data.reference_actions`, written once when the transition was stored) where the
        batch holds it, else computed."""
        stored = tensordict.get(NEXT_REF_ACTION, None)
        return self._mu(next_obs) if stored is None else stored

    def _demo_side(
        self, next_obs: torch.Tensor, heads, online: torch.Tensor | None
    ) -> torch.Tensor:
        """The reference values of the ``drlr`` rules: Q'(s'_j, mu(s'_j)) on demo states.

        ``drlr_nearest``: the k demo states nearest to each next state (``[B, k]``), mu's actions
        there read from :class:`~drlr.selection.nearest.NearestDemos`' cache; otherwise the
        demo rows' next states (split off by :meth:`_forward_mixed`, or the rows of this batch
        whose ``online`` weight is 0), else ``compare_batch_size`` states drawn from ``demo_states``.
        mu(s'_j) is the demo rows' stored ``("next", "ref_action")`` where the batch holds it
        (:mod:`drlr.data.reference_actions`), else computed.
        """
        if self.side == NEAREST_DEMOS:
            demo, a_demo = self._nearest(
                next_obs, self.demo_states, self.k, self.whitener, self.reference, self._mu
            )
            return self._target_q(demo, a_demo, heads)
        if self._demo_next_obs is not None and self._demo_next_obs.shape[0]:
            demo = self._demo_next_obs
            if self._demo_next_mu is not None:  # stored with the demo transitions
                return self._target_q(demo, self._demo_next_mu, heads)
        elif online is not None and bool((online == 0).any()):
            demo = next_obs[online == 0]
        elif self.demo_states is not None and self.compare_batch_size > 0:
            idx = torch.randint(
                self.demo_states.shape[0], (self.compare_batch_size,), device=next_obs.device
            )
            demo = self.demo_states[idx]
        else:
            raise DrlrError(
                f"selection rule {self.rule!r} needs demo rows in the batch ('is_demo') or demo_states "
                "with compare_batch_size > 0"
            )
        return self._target_q(demo, self._mu(demo), heads)

    def _next_value(
        self, tensordict: TensorDictBase, next_obs: torch.Tensor, a_rl: torch.Tensor
    ) -> torch.Tensor:
        """Q'(s_{t+1}, a*(s_{t+1})) ``[B]`` for the configured rule; records the diagnostics.

        - ``drlr`` rules: the demo side decides first; mu's action at s_{t+1} and its target value
          are computed only when some row takes it (on a GPU always, to avoid a host sync).
        - ``ibrl`` rules (IBRL, ``q_agent.py``): one random pair of the ensemble selects between
          mu and pi, and a fresh random pair evaluates the chosen action, so the max is not taken
          under the estimator that scores it (with twin critics both pairs are the twins).
        """
        n_heads = self.target_qvalue_network_params.batch_size[0]
        heads = random_heads(n_heads, self.num_min, next_obs.device)
        online = self._online_weight(tensordict)
        if self.side == NONE or self.side in DEMO_SIDES:
            q_rl = self._target_q(next_obs, a_rl, heads)
        else:
            q_rl_all = self._target_q_all(next_obs, a_rl)
            q_rl = min_over_heads(q_rl_all, self.num_min, heads)
        if self.side == NONE:
            self._record(q_rl, None, torch.zeros_like(q_rl, dtype=torch.bool), online)
            return q_rl
        if self.side in DEMO_SIDES:
            q_ref = self._demo_side(next_obs, heads, online)
            use_ref, q_ref_cmp = select_reference(
                self.rule, q_rl, q_ref, rl_weight=online, beta=self.beta
            )
            self._record(q_rl, q_ref_cmp, use_ref, online)
            if next_obs.device.type == "cpu" and not bool(use_ref.any()):
                return q_rl
            q_mu = self._target_q(next_obs, self._mu_next(tensordict, next_obs), heads)
            return torch.where(use_ref, q_mu, q_rl)
        q_mu_all = self._target_q_all(next_obs, self._mu_next(tensordict, next_obs))
        q_mu = min_over_heads(q_mu_all, self.num_min, heads)
        use_ref, q_ref_cmp = select_reference(self.rule, q_rl, q_mu, beta=self.beta)
        self._record(q_rl, q_ref_cmp, use_ref, online)
        fresh = random_heads(n_heads, self.num_min, next_obs.device)
        return min_over_heads(torch.where(use_ref, q_mu_all, q_rl_all), self.num_min, fresh)

    def _record(self, q_rl, q_ref_cmp, use_ref, online) -> None:
        """Detached means over the online rows (the rows whose targets the comparison decides)."""
        self._last_bootstrap = {
            "bootstrap_ref_selected": masked_mean(use_ref.float(), online).detach(),
            "bootstrap_q_rl": masked_mean(q_rl, online).detach(),
        }
        if q_ref_cmp is not None:
            self._last_bootstrap["bootstrap_q_ref"] = masked_mean(q_ref_cmp, online).detach()

    def _add_diagnostics(
        self, out: TensorDictBase, target: torch.Tensor, tensordict: TensorDictBase
    ) -> None:
        """Write the bootstrap diagnostics and the mean target into the loss output."""
        for key, value in self._last_bootstrap.items():
            out.set(key, value)
        out.set("target_value_mean", masked_mean(target.detach(), self._online_weight(tensordict)))
