"""IBRL's loss: TorchRL's TD3 loss with the bootstrap proposal of a selection rule."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import step_mdp
from torchrl.objectives import TD3Loss
from torchrl.objectives.utils import distance_loss

from drlr.losses.actor_terms import ACTOR_TERM_KEYS
from drlr.losses.bootstrap import BootstrapSelectionMixin, SelectionKeys


class IBRLLoss(BootstrapSelectionMixin, TD3Loss):
    r"""TD3 with IBRL's bootstrap proposal (Hu et al. 2023; Shen & Sloth eq. IBRL_crtic_update, target).

    The critic target is

    .. math::

        y = r_t + \gamma (1 - \mathrm{terminated})\, Q_{\phi'}(s_{t+1}, a^*(s_{t+1})),
        \quad a^* \in \{\mathrm{clip}(\pi_{\theta'}(s_{t+1}) + \epsilon), \mu(s_{t+1})\}

    with the RL candidate from the TARGET actor plus clipped smoothing noise (TD3) and a* chosen by
    the rule of ``selection`` (a :class:`~drlr.selection.Selection`, or ``rule="..."`` alone;
    :mod:`drlr.selection`): ``"ibrl"`` (per-sample argmax, IBRL, the default), ``"ibrl_soft"``
    (Boltzmann, ``beta``), or ``"drlr"`` (the paper's Ours_TD3). Q' is the min over a random pair
    of the ``N`` target critics (RED-Q; IBRL uses N = 5) or over both twins; with the IBRL rules
    one random pair selects the action and a fresh pair evaluates it (IBRL's ``q_agent.py``).
    Time-limit truncation is bootstrapped through. The options below are fields of
    :class:`~drlr.config.loss_options.LossOptions` (``options=``). The actor maximises the min over the ensemble
    (``actor_q_reduction="min"``, the default, as IBRL does), the mean (RED-Q) or TD3's first
    critic (``"first"``). Actor dropout and LayerNorm critics come from the networks
    (:class:`drlr.modules.nets.NetConfig`); the target actor runs with dropout as in IBRL. Demo rows
    (``is_demo``) are split off before the loss terms unless ``demos_in_loss`` (or
    ``demos_in_critic``: the critic only). ``bc_weight`` > 0 adds the Q-filtered behaviour-cloning
    term ``loss_bc`` (Nair et al. 2018; see :class:`~drlr.losses.DRLRLoss` and
    ``docs/beyond-the-paper.md``).

    Output: TD3's entries plus ``bootstrap_ref_selected``, ``bootstrap_q_ref``, ``bootstrap_q_rl``
    and ``target_value_mean`` (detached scalars); ``td_error`` ``[B]`` is written into the batch.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from drlr.modules.nets import make_critic, make_deterministic_actor
        >>> from drlr.losses import IBRLLoss
        >>> spec = Bounded(-torch.ones(2), torch.ones(2), (2,))
        >>> critics = [make_critic(3, 2) for _ in range(5)]
        >>> loss = IBRLLoss(make_deterministic_actor(3, spec), critics, make_deterministic_actor(3, spec),
        ...                 action_spec=spec, rule="ibrl")
        >>> loss.make_value_estimator(gamma=0.99)
        >>> batch = TensorDict({"observation": torch.randn(4, 3), "action": spec.rand((4,)),
        ...     "next": {"observation": torch.randn(4, 3), "reward": torch.randn(4, 1),
        ...              "done": torch.zeros(4, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(4, 1, dtype=torch.bool)}}, [4])
        >>> out = loss(batch)
        >>> (out["loss_qvalue"] + out["loss_actor"]).backward()
        >>> float(out["bootstrap_ref_selected"]) in (0.0, 0.25, 0.5, 0.75, 1.0)
        True
    """

    @dataclass
    class _AcceptedKeys(SelectionKeys, TD3Loss._AcceptedKeys):
        """TD3Loss's keys plus :class:`~drlr.losses.bootstrap.SelectionKeys` (is_demo, index, observation)."""

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    actor_output_keys = ("loss_actor", *ACTOR_TERM_KEYS)  # what skip_actor_terms leaves out
    default_rule = "ibrl"
    demos_train_by_default = True  # IBRL trains on the demo rows too
    actor_q_reductions = ("first", "min", "mean")

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """-Q(s, pi(s)) over the online rows, Q reduced over the ensemble by ``actor_q_reduction``;
        not computed (zero) with ``skip_actor_terms`` (TD3's delayed actor steps)."""
        if self.skip_actor_terms:
            zero = torch.zeros(tensordict.shape, device=tensordict.device)
            return zero.mean(), {"state_action_value_actor": zero}
        reduction = self.options.actor_q_reduction
        if reduction == "first":
            loss, metadata = super().actor_loss(tensordict)  # the mean of -Q_1 over the rows
            return self._normalized(loss, metadata["state_action_value_actor"][0]), metadata
        td = tensordict.select(*self.actor_network.in_keys, strict=False)
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            td = self.actor_network(td)
        td = td.select(*self.qvalue_network.in_keys, strict=False).expand(
            self.num_qvalue_nets, *td.batch_size
        )
        q = self._vmap_qvalue_network00(td, self._cached_detach_qvalue_network_params)
        q = q.get(self.tensor_keys.state_action_value).squeeze(-1)
        q_red = q.mean(0) if reduction == "mean" else q.min(0)[0]
        weights = self._maybe_get_priority_weight(tensordict)
        loss = self._reduce_loss(
            self._normalized(-q_red, q_red), tensordict=tensordict, weights=weights
        )
        return loss, {"state_action_value_actor": q.detach()}

    def _rl_candidate(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """The next observation and the target actor's smoothed action at it (TD3)."""
        act = tensordict.get(self.tensor_keys.action)
        noise = (torch.randn_like(act) * self.policy_noise).clamp(-self.noise_clip, self.noise_clip)
        next_td = step_mdp(tensordict).select(*self.actor_network.in_keys, strict=False)
        with self.target_actor_network_params.to_module(
            self.actor_network, preserve_module_state=False
        ):
            next_td = self.actor_network(next_td)
        a_rl = (next_td.get(self.tensor_keys.action) + noise).clamp(
            self.min_action, self.max_action
        )
        return next_td.get(self.tensor_keys.observation), a_rl

    def value_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Critic regression on the selected bootstrap (eq. IBRL_crtic_update)."""
        with self._critic_rows():
            weights = self._maybe_get_priority_weight(tensordict)
        tensordict = tensordict.clone(False)
        with torch.no_grad():
            next_obs, a_rl = self._rl_candidate(tensordict)
            q_next = self._next_value(tensordict, next_obs, a_rl)
        tensordict.set(("next", self.tensor_keys.state_action_value), q_next.unsqueeze(-1))
        target = self.value_estimator.value_estimate(tensordict).squeeze(-1)
        qval_td = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        qval_td = qval_td.expand(self.num_qvalue_nets, *tensordict.batch_size)
        current = self._vmap_qvalue_network00(qval_td, self.qvalue_network_params)
        current = current.get(self.tensor_keys.state_action_value).squeeze(-1)
        loss = distance_loss(
            current, target.expand_as(current), loss_function=self.loss_function
        ).sum(0)
        loss = self._reduce_loss(loss, tensordict=tensordict, weights=weights)
        self._last_target = target
        metadata = {
            "td_error": (current - target).pow(2).detach(),
            "next_state_value": q_next.detach(),
            "pred_value": current.detach(),
            "target_value": target.detach(),
        }
        return loss, metadata

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """TD3's losses plus the detached bootstrap diagnostics (see the class docstring)."""
        return self._forward_mixed(tensordict, super().forward)
