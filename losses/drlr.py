"""DRLR's loss: TorchRL's SAC loss with the bootstrap action chosen by a selection rule."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import distance_loss

from drlr.losses.actor_terms import ACTOR_TERM_KEYS
from drlr.losses.bootstrap import BootstrapSelectionMixin, SelectionKeys
from drlr.modules.tanh_gaussian import TanhGaussianHead
from drlr.selection import ensemble_q


class DRLRLoss(BootstrapSelectionMixin, SACLoss):
    r"""SAC with the DRLR bootstrap (Shen & Sloth, eq. target_est_sac, eq. action_seclect).

    The critic target is

    .. math::

        y = r_t + \gamma (1 - \mathrm{terminated}) \bigl(Q_{\phi'}(s_{t+1}, a^*(s_{t+1}))
            - \alpha \log \pi_\theta(\tilde a_{t+1} \mid s_{t+1})\bigr),
        \quad \tilde a_{t+1} \sim \pi_\theta(\cdot \mid s_{t+1})

    where a* is chosen by ``rule`` (see :mod:`drlr.selection`; ``"drlr"`` is the paper's rule:
    mu(s_{t+1}) for the whole batch when the mean Q'(s', mu(s')) over demo states s' beats the mean
    Q'(s_{t+1}, pi(s_{t+1})) over the online rows, else the RL sample). Q' is the min over the twin
    target heads, or over a random pair of an ensemble (``num_min``). The rule and its settings
    come as one :class:`~drlr.selection.Selection` (``selection=``; ``rule="..."`` alone is a
    shortcut, default ``"drlr"``); the options of the loss terms as one
    :class:`~drlr.config.loss_options.LossOptions` (``options=``; the names below are its fields).
    Notes:

    - the entropy term always uses the log-prob of the RL sample, even when mu's action wins; the
      authors' code does so and this loss keeps it;
    - time-limit truncation is bootstrapped through; only ``terminated`` stops the bootstrap;
    - the critic (eq. crtic_update), actor (eq. actor_update) and temperature losses are SAC's;
      they are computed on the online rows only (demo rows get weight 0) unless ``demos_in_loss``;
    - ``actor_q_reduction="mean"`` trains the actor on the mean over all critics (RLPD).

    Beyond the paper (off by default, ``docs/beyond-the-paper.md``): ``demos_in_critic`` trains the
    critic on the demo rows too (RLPD's symmetric sampling; they still serve the comparison, the
    actor and temperature stay on the online rows); ``bc_weight`` > 0 adds the Q-filtered
    behaviour-cloning term ``loss_bc`` of Nair et al. 2018 for the actor (see
    :meth:`~drlr.losses.actor_terms.ActorTermsMixin._bc_loss`; ``bc_anneal``, ``bc_filter``,
    ``bc_target``), logged with ``bc_filtered``; ``q_normalize`` scales the actor's RL term as
    TD3+BC does.

    Keys (``loss.set_keys``): SACLoss's, plus ``is_demo`` (``[B, 1]`` bool, True on demo rows of
    the mixed batch) and ``observation`` (the state read by the reference and critic).

    The output holds SAC's ``loss_actor``, ``loss_qvalue``, ``loss_alpha``, ``alpha``, ``entropy``
    and the detached diagnostics ``bootstrap_ref_selected`` (fraction of online rows bootstrapped
    with mu's action), ``bootstrap_q_ref`` (the reference value compared), ``bootstrap_q_rl``
    (mean Q'(s_{t+1}, pi(s_{t+1}))) and ``target_value_mean``; it writes ``td_error`` ``[B]``.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from drlr.modules.nets import make_sac_actor, make_critic, make_deterministic_actor
        >>> from drlr.losses import DRLRLoss
        >>> spec = Bounded(-torch.ones(2), torch.ones(2), (2,))
        >>> loss = DRLRLoss(make_sac_actor(3, spec), make_critic(3, 2), make_deterministic_actor(3, spec))
        >>> loss.make_value_estimator(gamma=0.99)
        >>> n = 6
        >>> batch = TensorDict({"observation": torch.randn(n, 3), "action": spec.rand((n,)),
        ...     "is_demo": torch.arange(n).reshape(n, 1) >= 4,
        ...     "next": {"observation": torch.randn(n, 3), "reward": torch.randn(n, 1),
        ...              "done": torch.zeros(n, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(n, 1, dtype=torch.bool)}}, [n])
        >>> out = loss(batch)
        >>> (out["loss_qvalue"] + out["loss_actor"] + out["loss_alpha"]).backward()
        >>> batch["td_error"].shape
        torch.Size([6])
    """

    @dataclass
    class _AcceptedKeys(SelectionKeys, SACLoss._AcceptedKeys):
        """SACLoss's keys plus :class:`~drlr.losses.bootstrap.SelectionKeys` (is_demo, index, observation)."""

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    # what skip_actor_terms leaves out
    actor_output_keys = ("loss_actor", "loss_alpha", "entropy", *ACTOR_TERM_KEYS)
    default_rule = "drlr"
    demos_train_by_default = False
    actor_q_reductions = ("min", "mean")

    def __init__(self, *args, **kwargs) -> None:
        """See :class:`~drlr.losses.bootstrap.BootstrapSelectionMixin` for the arguments
        (``options``: :class:`~drlr.config.loss_options.LossOptions`), SACLoss's as keywords."""
        super().__init__(*args, **kwargs)
        self._pi_head = TanhGaussianHead.of(self.actor_network, self.tensor_keys.observation)

    def _pi_sample(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action of pi and its log-prob at the rows' observations.

        Through :class:`~drlr.modules.tanh_gaussian.TanhGaussianHead` when the actor is drlr's
        tanh-Gaussian (the same numbers as TorchRL's ``get_dist`` path, without building the
        distribution), else through TorchRL's ``get_dist`` on a shallow copy of the rows.
        """
        if self._pi_head is not None:
            return self._pi_head(tensordict.get(self.tensor_keys.observation))
        with (
            set_exploration_type(ExplorationType.RANDOM),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            return compute_rsample_log_prob(self.actor_network.get_dist(tensordict.copy()))

    def _critic_q(self, params: TensorDictBase, obs: torch.Tensor, action: torch.Tensor):
        """Q of every critic of the ensemble under ``params`` (``[N, B]``)."""
        return ensemble_q(self.qvalue_network, params, obs, action, self.tensor_keys.observation)

    def qvalue_v2_loss(self, tensordict: TensorDictBase):
        """SAC's critic loss (eq. crtic_update) on the target of :meth:`_compute_target_v2`.

        TorchRL's ``SACLoss.qvalue_v2_loss`` on tensors: the critics evaluated at once on their
        stacked parameters, no TensorDict round trip. Its row weights keep the demo rows with
        ``demos_in_critic``. Returns the loss and the ``td_error`` (max over critics, ``[B]``).
        """
        with self._critic_rows():
            weights = self._maybe_get_priority_weight(tensordict)
        target = self._compute_target_v2(tensordict)
        keys = self.tensor_keys
        obs, action = tensordict.get(keys.observation), tensordict.get(keys.action)
        pred = self._critic_q(self.qvalue_network_params, obs, action)
        td_error = (pred - target).abs()
        loss = distance_loss(pred, target.expand_as(pred), loss_function=self.loss_function).sum(0)
        loss = self._reduce_loss(loss, tensordict=tensordict, weights=weights)
        return loss, {"td_error": td_error.detach().max(0)[0]}

    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        """Eq. target_est_sac: ``[B]`` targets with a* from the rule and the RL sample's log-prob."""
        if getattr(self.value_estimator, "average_rewards", False):
            tensordict = tensordict.clone(False)  # the estimator rewrites the rewards
        with torch.no_grad():
            next_td = tensordict.get("next")
            a_rl, log_prob = self._pi_sample(next_td)
            q_next = self._next_value(tensordict, next_td.get(self.tensor_keys.observation), a_rl)
            next_value = q_next - self._alpha * log_prob.reshape(q_next.shape)
            target = self.value_estimator.value_estimate(
                tensordict, next_value=next_value.unsqueeze(-1)
            ).squeeze(-1)
        self._last_target = target
        return target

    def actor_loss(
        self, tensordict: TensorDictBase
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """SAC's actor loss (eq. actor_update): alpha log pi(a~|s) - Q(s, a~) through detached
        critic weights, Q the min over the critics or, with ``actor_q_reduction="mean"``, their mean
        (RLPD). With ``skip_actor_terms`` (a step whose actor and temperature do not update) it is
        not computed: zero loss and log-prob."""
        if self.skip_actor_terms:
            zero = torch.zeros(tensordict.shape, device=tensordict.device)
            return zero.mean(), {"log_prob": zero}
        weights = self._maybe_get_priority_weight(tensordict)
        a, log_prob = self._pi_sample(tensordict)
        obs = tensordict.get(self.tensor_keys.observation)
        q = self._critic_q(self._cached_detached_qvalue_params, obs, a)
        q = q.min(0)[0] if self.options.actor_q_reduction == "min" else q.mean(0)
        loss = self._normalized(self._alpha * log_prob - q, q)
        return self._reduce_loss(loss, tensordict=tensordict, weights=weights), {
            "log_prob": log_prob.detach()
        }

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """SAC's losses plus the detached bootstrap diagnostics (see the class docstring)."""
        return self._forward_mixed(tensordict, super().forward)
