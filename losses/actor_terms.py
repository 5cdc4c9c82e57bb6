"""The actor's terms beyond the paper: behaviour cloning toward mu or the demos, and TD3+BC's
normalisation of the RL term (``docs/beyond-the-paper.md``).

:class:`ActorTermsMixin` gives a selection loss (:class:`~drlr.losses.DRLRLoss`,
:class:`~drlr.losses.IBRLLoss`) its ``loss_bc`` term and the scale of its RL term, configured by
the loss's :class:`~drlr.config.loss_options.LossOptions` (``bc_weight``, ``bc_anneal``,
``bc_filter``, ``bc_target``, ``q_normalize``), and pi's deterministic action through the trainable
parameters, which the BC term and pi's pretraining (:mod:`drlr.run.actor_pretrain`) fit.

It reads from the loss it is mixed into: ``options``, ``reference``, ``num_min``, the target
critic (``_target_q``, ``target_qvalue_network_params``), mu (``_mu``) and the last bootstrap's
diagnostics (``_last_bootstrap``), all set up by
:class:`~drlr.losses.bootstrap.BootstrapSelectionMixin`.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from drlr.selection import random_heads

ACTOR_TERM_KEYS = ("loss_bc", "bc_filtered")  # what the BC term writes into the loss output


class ActorTermsMixin:
    """The BC term and TD3+BC's normalisation of a selection loss (see the module docstring)."""

    def _normalized(self, loss: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        r"""The per-row actor RL term times TD3+BC's :math:`\lambda = \alpha / \mathrm{mean}_i|Q(s_i,
        \pi(s_i))|` (detached; Fujimoto & Gu 2021, eq. 3, alpha = ``q_normalize``, 2.5 there):
        with ``bc_weight`` 1 the BC term and the RL term keep comparable scales whatever the reward
        scale; then times ``actor_rl_weight`` (0: the BC-only control). Unchanged when
        ``q_normalize`` is 0 and ``actor_rl_weight`` 1."""
        alpha = self.options.q_normalize
        if alpha:
            loss = loss * (alpha / q.detach().abs().mean().clamp_min(1e-6))
        return self._rl_weighted(loss)

    def _rl_weighted(self, loss: torch.Tensor) -> torch.Tensor:
        """The actor's RL term times ``actor_rl_weight`` (0: the BC-only control arm)."""
        weight = self.options.actor_rl_weight
        return loss if weight == 1 else loss * weight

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

    def _add_actor_terms(self, out: TensorDictBase, tensordict: TensorDictBase) -> None:
        """Write ``loss_bc`` and ``bc_filtered`` into ``out`` when the BC term is on and the
        actor updates this step (every row of the mixed batch ``tensordict``)."""
        if self.options.bc_weight > 0 and not self.skip_actor_terms:
            loss_bc, filtered = self._bc_loss(tensordict)
            out.set("loss_bc", loss_bc)
            out.set("bc_filtered", filtered)

    def _bc_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        r"""Q-filtered behaviour cloning (Nair et al. 2018, "Overcoming exploration in reinforcement
        learning with demonstrations", ICRA 2018, arXiv:1709.10089: the behaviour cloning loss and
        its Q-filter), on every row of the (mixed) batch:

        .. math::

            L_{BC} = w\, c\, \frac{1}{B} \sum_i \mathbb{1}\bigl[Q'(s_i, a^*_i) > Q'(s_i, \pi(s_i))\bigr]
                \, \lVert \pi(s_i) - a^*_i \rVert^2

        - a*_i: the row's own action on demo rows (``is_demo`` True: the demonstrator's action,
          demo-storage rows and demo transitions prefilled into replay alike), mu(s_i) on the
          other rows (``bc_target="reference"``; no term there without a reference policy or with
          ``bc_target="demos"``);
        - pi(s_i): pi's deterministic action (:meth:`deterministic_action`), the only path of the
          gradient;
        - the filter (``bc_filter="q"``) is per row, as in Nair et al., for every rule, DRLR's
          batch rule included: Q' is the target critic reduced as in the bootstrap (min over the
          twins, or over one random pair of an ensemble shared by both actions), under
          ``no_grad`` with the reference, so no gradient reaches the critics or mu;
          ``bc_filter="none"`` keeps every row with a target (plain BC, as TD3+BC);
        - w = ``bc_weight``; c = 1 (``bc_anneal="none"``) or, with ``"selection"``, the
          ``bootstrap_ref_selected`` fraction of this gradient step (for ``drlr``, the batch
          decision: 1 while the rule bootstraps with mu, 0 once pi's value beats the demo value).

        Returns ``(loss_bc, bc_filtered)``: the term and the fraction of rows whose filter is on.
        """
        opts = self.options
        obs = tensordict.get(self.tensor_keys.observation)
        pi = self.deterministic_action(tensordict)
        with torch.no_grad():
            a_star, has_target = self._bc_targets(tensordict, obs)
            # drawn whatever the filter, so that the random stream (and every run) is the same
            heads = random_heads(
                self.target_qvalue_network_params.batch_size[0], self.num_min, obs.device
            )
            keep = has_target
            if opts.bc_filter == "q":  # "none" needs no critic value
                better = self._target_q(obs, a_star, heads) > self._target_q(
                    obs, pi.detach(), heads
                )
                keep = better & has_target
        err = (pi - a_star).pow(2).sum(-1)
        term = torch.where(keep, err, torch.zeros_like(err)).mean()
        scale = opts.bc_weight
        if opts.bc_anneal == "selection":
            scale = scale * self._last_bootstrap["bootstrap_ref_selected"]
        return scale * term, keep.float().mean().detach()

    def _bc_targets(
        self, tensordict: TensorDictBase, obs: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """a* of every row and whether the row has one (``[B, A]``, ``[B]`` bool): the demo
        action on demo rows, mu's action elsewhere (``bc_target="reference"`` with a reference)."""
        is_demo = tensordict.get(self.tensor_keys.is_demo, None)
        is_demo = (
            torch.zeros(tensordict.shape, dtype=torch.bool, device=obs.device)
            if is_demo is None
            else is_demo.reshape(tensordict.shape)
        )
        demo_action = tensordict.get(self.tensor_keys.action)
        if self.reference is not None and self.options.bc_target == "reference":
            a_star = torch.where(is_demo.unsqueeze(-1), demo_action, self._mu(obs))
            return a_star, torch.ones_like(is_demo)
        return demo_action, is_demo
