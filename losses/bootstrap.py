"""The bootstrap proposal shared by :class:`~drlr.losses.DRLRLoss` and :class:`~drlr.losses.IBRLLoss`.

:class:`BootstrapSelectionMixin` adds to a TorchRL loss:

- the frozen reference policy mu (a plain attribute: not a parameter of the loss, never trained,
  not in its ``state_dict``);
- the selection rule of :mod:`drlr.selection` applied at s_{t+1} (eq. target_est / target_est_sac):
  given the RL candidate a_rl(s_{t+1}) and mu(s_{t+1}), it returns Q'(s_{t+1}, a*(s_{t+1}));
- the demo rows of a mixed batch (``is_demo`` True and ``index`` < 0): they serve the ``drlr`` comparison
  (mean Q'(s', mu(s')) over the demo rows' next states) and are split off before the loss terms
  unless ``demos_in_loss`` (RLPD), so the actor and critics run on the online rows only;
- detached diagnostics of the last bootstrap (``bootstrap_*`` entries of the loss output);
- two options beyond the paper (off by default; ``docs/beyond-the-paper.md``):
  ``demos_in_critic`` (the demo rows train the critic, RLPD's symmetric sampling, while the actor
  and temperature stay on the online rows) and the Q-filtered behaviour-cloning term
  ``loss_bc`` of Nair et al. 2018 (``bc_weight``, ``bc_anneal``; :meth:`_bc_loss`).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.envs.utils import ExplorationType, set_exploration_type

from drlr import DrlrError
from drlr.data.reference_actions import NEXT_REF_ACTION
from drlr.modules.critic_ensemble import stacked_critic
from drlr.selection import (
    DEMO_SIDES,
    NEAREST_DEMOS,
    NONE,
    NearestDemos,
    Selection,
    ensemble_q,
    get_rule,
    masked_mean,
    min_over_heads,
    online_weight,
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
BC_ANNEALS = ("none", "selection")
BC_FILTERS = ("q", "none")
BC_TARGETS = ("reference", "demos")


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


def _row_split(mask: torch.Tensor) -> tuple[slice | torch.Tensor, slice | torch.Tensor]:
    """Indices of the True and the False rows of ``mask``: two slices when the True rows are a
    prefix (a TensorDict slice is a view, a boolean index a copy), else the mask and its negation."""
    k = int(mask.sum())
    if bool(mask[:k].all()):
        return slice(0, k), slice(k, None)
    return mask, ~mask


class BootstrapSelectionMixin:
    """Selection of the bootstrap action for a TorchRL SAC / TD3 loss (see the module docstring).

    Pass the base loss's keyword arguments through :meth:`_base_kwargs`, then call
    :meth:`_init_selection` at the end of the loss's ``__init__``.
    """

    @staticmethod
    def _base_kwargs(
        qvalue_network: Any, kwargs: dict[str, Any], actor_q_reduction: str, allowed: Sequence[str]
    ) -> dict[str, Any]:
        """Check ``actor_q_reduction``; a list of critics sets the ensemble size; l2 by default."""
        if actor_q_reduction not in allowed:
            raise DrlrError(
                f"unknown actor_q_reduction {actor_q_reduction!r}: use one of {tuple(allowed)}"
            )
        if isinstance(qvalue_network, list):
            kwargs["num_qvalue_nets"] = len(qvalue_network)
        kwargs.setdefault("loss_function", "l2")
        return kwargs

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
        *,
        demo_states: torch.Tensor | None,
        demos_in_loss: bool,
        demos_in_critic: bool = False,
        bc_weight: float = 0.0,
        bc_anneal: str = "none",
    ) -> None:
        rule = selection.rule
        side = get_rule(rule).side
        if bc_weight < 0:
            raise DrlrError(
                f"bc_weight must be >= 0 (0 turns the Q-filtered BC term off), got {bc_weight}"
            )
        if bc_anneal not in BC_ANNEALS:
            raise DrlrError(f"unknown bc_anneal {bc_anneal!r}: use one of {BC_ANNEALS}")
        if bc_anneal == "selection" and side == NONE:
            raise DrlrError(
                "bc_anneal='selection' needs a selection rule (it scales by the reference-selection fraction)"
            )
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
        self.demos_in_loss = demos_in_loss
        self.demos_in_critic = demos_in_critic
        self.bc_weight, self.bc_anneal = float(bc_weight), bc_anneal
        self._critic_term = False  # True while the critic loss reads the row weights
        demo = None if demo_states is None else demo_states.detach().clone()
        self.register_buffer("demo_states", demo, persistent=False)
        self.register_buffer("whitener", selection.whitener, persistent=False)
        self._nearest = NearestDemos()  # drlr_nearest's search and mu(demo states), cached
        self._last_bootstrap: dict[str, torch.Tensor] = {}
        self._demo_next_obs: torch.Tensor | None = None  # set by _forward_mixed for one call
        self._demo_next_mu: torch.Tensor | None = None  # their stored mu(s'), when the batch has it
        # Set by the trainer's stepper on gradient steps whose actor (and temperature) optimiser
        # does not step (TD3's delayed actor, UTD > 1): the actor terms are then not computed.
        self.skip_actor_terms = False

    # -- demo rows ---------------------------------------------------------------------------------
    def _online_weight(self, tensordict: TensorDictBase) -> torch.Tensor | None:
        """1 on online rows, 0 on demo rows (``[B]``; see :func:`drlr.selection.online_weight`).

        Remembered for the last tensordict asked about (the loss terms of one forward ask up to
        six times about the same rows); :meth:`_forward_mixed` forgets it when it returns.
        """
        memo = self.__dict__.get("_online_memo")
        if memo is not None and memo[0] is tensordict:
            return memo[1]
        weight = online_weight(tensordict, self.tensor_keys.is_demo, self.tensor_keys.index)
        self.__dict__["_online_memo"] = (tensordict, weight)
        return weight

    def _maybe_get_priority_weight(self, tensordict: TensorDictBase) -> torch.Tensor | None:
        """Priority weights times the online mask: demo rows do not train unless ``demos_in_loss``
        (every term) or ``demos_in_critic`` (the critic term only)."""
        weights = super()._maybe_get_priority_weight(tensordict)
        demos_train = self.demos_in_loss or (self.demos_in_critic and self._critic_term)
        online = None if demos_train else self._online_weight(tensordict)
        if online is None:
            return weights
        return online if weights is None else weights * online

    @contextmanager
    def _critic_rows(self) -> Iterator[None]:
        """While the critic loss runs: with ``demos_in_critic`` its row weights keep the demo rows."""
        self._critic_term = True
        try:
            yield
        finally:
            self._critic_term = False

    # -- mixed batches -----------------------------------------------------------------------------
    def _forward_mixed(self, tensordict: TensorDictBase, base_forward) -> TensorDictBase:
        """Run the base loss on the rows that train; demo rows only serve the comparison.

        Unless ``demos_in_loss`` or ``demos_in_critic``, the demo rows of a mixed batch are split
        off before the loss terms (their weight there is 0, so the losses are those of the online
        rows alone); their next states are kept for the ``drlr`` comparison. With
        ``demos_in_critic`` every row reaches the loss and the row weights (online mask) keep the
        actor and temperature terms on the online rows. The ``td_error`` priority is written
        back for every row of ``tensordict`` (0 on split-off demo rows). The split is a slice
        when the online rows come first (drlr's mixed batches), else one boolean index (a host
        sync on a GPU, free on a CPU). With ``bc_weight > 0`` the Q-filtered BC term
        (:meth:`_bc_loss`) is added on every row of ``tensordict``.
        """
        self._demo_next_obs = self._demo_next_mu = None
        online = self._online_weight(tensordict)
        mask = None if online is None else online.bool()
        if mask is not None and not bool(mask.all()):
            mask, demo_rows = _row_split(mask)
            obs_key = ("next", self.tensor_keys.observation)
            self._demo_next_obs = tensordict.get(obs_key)[demo_rows]
            stored = tensordict.get(NEXT_REF_ACTION, None)
            self._demo_next_mu = None if stored is None else stored[demo_rows]
        split = not (self.demos_in_loss or self.demos_in_critic)
        if mask is not None and self._demo_next_obs is not None and split:
            rows = tensordict[mask]
        else:
            rows, mask = tensordict, None
        try:
            out = base_forward(rows)
        finally:
            self._demo_next_obs = self._demo_next_mu = None
            self.__dict__["_online_memo"] = None
        if mask is not None:
            priority = rows.get(self.tensor_keys.priority)
            full = priority.new_zeros(tensordict.shape)
            full[mask] = priority
            tensordict.set(self.tensor_keys.priority, full)
        self._add_diagnostics(out, self._last_target, rows)
        if self.bc_weight > 0 and not self.skip_actor_terms:
            loss_bc, filtered = self._bc_loss(tensordict)
            out.set("loss_bc", loss_bc)
            out.set("bc_filtered", filtered)
        return out

    # -- actor terms beyond the paper ---------------------------------------------------------------
    bc_filter = "q"  # Nair et al.'s Q-filter on the BC rows; "none": every row with a target
    q_normalize = 0.0  # TD3+BC's alpha: the actor's RL term scaled by alpha / mean|Q|; 0 = off
    bc_target = "reference"  # a* of the BC term on non-demo rows: mu's action; "demos": none

    def configure_actor_terms(
        self, bc_filter: str = "q", q_normalize: float = 0.0, bc_target: str = "reference"
    ) -> None:
        """Options of the actor's loss beyond the paper (``docs/beyond-the-paper.md``):

        - ``bc_filter``: ``"q"`` (default) keeps the BC term of :meth:`_bc_loss` on the rows whose
          target critic values a* above pi's action; ``"none"`` keeps it on every row with a target
          (plain behaviour cloning, as in TD3+BC);
        - ``q_normalize`` alpha > 0: the RL term of the actor loss (SAC's alpha log pi - Q, TD3's
          -Q) is multiplied by lambda = alpha / mean_i |Q(s_i, pi(s_i))| (detached), TD3+BC's
          normalisation (Fujimoto & Gu 2021, eq. 3, alpha = 2.5 there): with ``bc_weight`` 1 the
          BC term and the RL term then keep comparable scales whatever the reward scale;
        - ``bc_target``: ``"reference"`` (default) clones mu's action on the rows that are not
          demo rows and the demonstrator's on demo rows; ``"demos"`` clones the demonstrator's
          action on the demo rows only (TD3+BC's dataset actions), so a reference weaker than the
          demos does not pull pi toward it.
        """
        if bc_target not in BC_TARGETS:
            raise DrlrError(f"unknown bc_target {bc_target!r}: use one of {BC_TARGETS}")
        if bc_filter not in BC_FILTERS:
            raise DrlrError(f"unknown bc_filter {bc_filter!r}: use one of {BC_FILTERS}")
        if q_normalize < 0:
            raise DrlrError(f"q_normalize must be >= 0 (0 = off), got {q_normalize}")
        self.bc_filter, self.q_normalize = bc_filter, float(q_normalize)
        self.bc_target = bc_target

    def _normalized(self, loss: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """The per-row actor loss times TD3+BC's lambda = q_normalize / mean|Q| (unchanged when off)."""
        if not self.q_normalize:
            return loss
        return loss * (self.q_normalize / q.detach().abs().mean().clamp_min(1e-6))

    # -- Q-filtered behaviour cloning --------------------------------------------------------------
    def deterministic_action(self, tensordict: TensorDictBase) -> torch.Tensor:
        """pi's deterministic action at the rows (for SAC the tanh of the Gaussian mean scaled to
        the action box, what evaluation deploys; for TD3 the actor's output) through the loss's
        trainable actor parameters: the gradient reaches them (the BC term, pretraining)."""
        with (
            set_exploration_type(ExplorationType.DETERMINISTIC),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            td = tensordict.select(*self.actor_network.in_keys, strict=False).copy()
            return self.actor_network(td).get(self.tensor_keys.action)

    def _bc_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        r"""Q-filtered behaviour cloning (Nair et al. 2018, "Overcoming exploration in reinforcement
        learning with demonstrations", ICRA 2018, arXiv:1709.10089: the behaviour cloning loss and
        its Q-filter), on every row of the (mixed) batch:

        .. math::

            L_{BC} = w\, c\, \frac{1}{B} \sum_i \mathbb{1}\bigl[Q'(s_i, a^*_i) > Q'(s_i, \pi(s_i))\bigr]
                \, \lVert \pi(s_i) - a^*_i \rVert^2

        - a*_i: the row's own action on demo rows (``is_demo`` True: the demonstrator's action,
          demo-storage rows and demo transitions prefilled into replay alike), mu(s_i) on the
          other rows (no term there without a reference policy);
        - pi(s_i): pi's deterministic action (for SAC the tanh of the Gaussian mean scaled to the
          action box, what evaluation deploys; for TD3 the actor's output), the only path of the
          gradient;
        - the filter is per row, as in Nair et al. (Q-filter), for every rule, DRLR's batch rule
          included: Q' is the target critic reduced as in the bootstrap (min over the twins, or
          over one random pair of an ensemble shared by both actions); it is computed under
          ``no_grad`` with the reference, so no gradient reaches the critics or mu;
        - w = ``bc_weight``; c = 1 (``bc_anneal="none"``) or, with ``"selection"``, the
          ``bootstrap_ref_selected`` fraction of this gradient step (for ``drlr``, the batch
          decision: 1 while the rule bootstraps with mu, 0 once pi's value beats the demo value).

        Returns ``(loss_bc, bc_filtered)``: the term and the fraction of rows whose filter is on.
        """
        keys = self.tensor_keys
        obs = tensordict.get(keys.observation)
        pi = self.deterministic_action(tensordict)
        with torch.no_grad():
            is_demo = tensordict.get(keys.is_demo, None)
            is_demo = (
                torch.zeros(tensordict.shape, dtype=torch.bool, device=obs.device)
                if is_demo is None
                else is_demo.reshape(tensordict.shape)
            )
            demo_action = tensordict.get(keys.action)
            if self.reference is not None and self.bc_target == "reference":
                a_star = torch.where(is_demo.unsqueeze(-1), demo_action, self._mu(obs))
                has_target = torch.ones_like(is_demo)
            else:
                a_star, has_target = demo_action, is_demo
            # drawn whatever the filter, so that the random stream (and every run) is the same
            heads = random_heads(
                self.target_qvalue_network_params.batch_size[0], self.num_min, obs.device
            )
            keep = has_target
            if self.bc_filter == "q":  # "none" needs no critic value
                better = self._target_q(obs, a_star, heads) > self._target_q(
                    obs, pi.detach(), heads
                )
                keep = better & has_target
        err = (pi - a_star).pow(2).sum(-1)
        term = torch.where(keep, err, torch.zeros_like(err)).mean()
        scale = self.bc_weight
        if self.bc_anneal == "selection":
            scale = scale * self._last_bootstrap["bootstrap_ref_selected"]
        return scale * term, keep.float().mean().detach()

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
