""":class:`ActionSelector`: the selection rules of :mod:`drlr.selection.rules` applied while acting (Algorithm 1, lines 7-9),
writing ``action``, ``ref_selected``, ``q_ref`` and ``q_rl``; the reference policy's plain action; the selectors'
cached demo-side values."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.envs.utils import ExplorationType, exploration_type, set_exploration_type
from torchrl.modules import Actor

from drlr import DrlrError
from drlr.modules.tanh_gaussian import TanhGaussianHead
from drlr.selection.nearest import NearestDemos
from drlr.selection.pi_episodes import PI_EPISODE_KEY
from drlr.selection.registry import DEMO_MEAN, DEMO_SIDES, NEAREST_DEMOS, NONE, STATE
from drlr.selection.rules import (
    ensemble_q,
    min_over_heads,
    random_heads,
    select_reference,
)
from drlr.selection.settings import Selection

EVAL_MODES = ("rl", "hybrid")


def refresh_selector(policy: nn.Module) -> None:
    """Recompute the cached demo-side value of every :class:`ActionSelector` in ``policy``
    (after new weights were loaded into it); a no-op for policies without one."""
    for module in policy.modules():
        if isinstance(module, ActionSelector):
            module.refresh_demo_value()


def selector_values(policy: nn.Module) -> list[torch.Tensor]:
    """The cached demo-side values of the :class:`ActionSelector` modules in ``policy``. They are
    not in its state dict (old checkpoints load); a run's checkpoint keeps them, so a resumed run
    acts on the value the uninterrupted run had instead of a fresh random demo batch's."""
    return [m.demo_value.clone() for m in policy.modules() if isinstance(m, ActionSelector)]


def load_selector_values(policy: nn.Module, values: list[torch.Tensor] | None) -> None:
    """Put back :func:`selector_values` (after :func:`refresh_selector`); None: keep the refresh."""
    selectors = [m for m in policy.modules() if isinstance(m, ActionSelector)]
    if values is not None and len(values) == len(selectors):
        for module, value in zip(selectors, values, strict=True):
            module.demo_value.copy_(value)


def _pi_episode_rows(tensordict: TensorDictBase) -> torch.Tensor | None:
    """The ``pi_episode`` flags of a step's rows (flat), or None where the env has no
    :class:`~drlr.selection.pi_episodes.PiEpisodes` transform (evaluation envs, the default)."""
    flags = tensordict.get(PI_EPISODE_KEY, None)
    return None if flags is None else flags.reshape(-1)


_PLAIN_MODULES = (TensorDictModule, Actor)  # exactly these classes: no exploration-type behaviour


def reference_action(
    reference: TensorDictModuleBase, obs: torch.Tensor, obs_key="observation", action_key="action"
) -> torch.Tensor:
    """mu(s) under deterministic exploration. A plain ``TensorDictModule`` / ``Actor`` from
    ``obs_key`` to ``action_key`` (drlr's BC and TD3+BC policies) runs its network on the tensor;
    any other module gets a TensorDict."""
    if type(reference) in _PLAIN_MODULES and list(reference.in_keys) == [obs_key]:
        if list(reference.out_keys) == [action_key]:
            return reference.module(obs)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = TensorDict({obs_key: obs}, obs.shape[:-1])
        return reference(td).get(action_key)


class InferenceMode(TensorDictModuleBase):
    """Runs ``module`` in eval mode (no dropout) for acting; its training mode is restored after.

    IBRL's actor uses dropout in its losses and its target (bootstrap) but acts without it; the
    same module object is shared with the loss, so it cannot simply be switched to eval mode.
    """

    def __init__(self, module: TensorDictModuleBase) -> None:
        super().__init__()
        self.module = module
        self.in_keys, self.out_keys = list(module.in_keys), list(module.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        was_training = self.module.training
        self.module.eval()
        try:
            return self.module(tensordict)
        finally:
            self.module.train(was_training)


class ActionSelector(TensorDictModuleBase):
    """Acting policy of DRLR / IBRL: the RL policy, the reference policy and the target critic.

    Per call (one environment step of every env in the batch) it proposes pi(s) (sampled under
    random exploration, the mean otherwise) and mu(s), scores them with the LOSS's target critic
    parameters (``loss.target_qvalue_network_params``; TorchRL re-creates ensemble parameters inside
    the loss, so the critic module passed to the loss must not be used), applies the rule of
    ``selection`` (a :class:`~drlr.selection.Selection`; ``rule="..."`` alone is a shortcut,
    default ``"drlr"``) and writes:

    - ``action``: the chosen action;
    - ``ref_selected`` ``[..., 1]`` bool: the reference policy acted;
    - ``q_ref`` ``[..., 1]``: the reference value compared (``drlr``: the mean of
      Q'(s'_j, mu(s'_j)) over ``compare_batch_size`` demo states, drawn and evaluated once per
      update round by :meth:`refresh_demo_value`, at every step until its first call);
    - ``q_rl`` ``[..., 1]``: Q'(s, pi(s)).

    Everything it needs is a parameter or buffer inside it (actor, reference, target critic params,
    demo states), so ``collector.update_policy_weights_()`` ships all of it to the workers, and it
    pickles for spawned multi-process collectors. ``mode="rl"`` acts with pi only (the flags stay
    False); ``"hybrid"`` applies the rule.
    """

    def __init__(
        self,
        rl_policy: TensorDictModuleBase,
        reference: TensorDictModuleBase,
        critic: TensorDictModuleBase,
        critic_params: TensorDictBase,
        demo_states: torch.Tensor | None = None,
        *,
        rule: str | None = None,
        selection: Selection | None = None,
        mode: str = "hybrid",
        action_key: str = "action",
        observation_key: str = "observation",
    ) -> None:
        super().__init__()
        selection = Selection.of(selection, rule, default_rule="drlr")
        rule = selection.rule
        side = selection.side
        if mode not in EVAL_MODES:
            raise DrlrError(f"unknown selector mode {mode!r}: choose one of {list(EVAL_MODES)}")
        if side in DEMO_SIDES and demo_states is None:
            raise DrlrError(
                f"selection rule {rule!r} needs demo states: pass the demo observations"
            )
        self.rl_policy, self.reference, self.critic = rl_policy, reference, critic
        self.critic_params = critic_params
        self.selection, self.rule, self.side, self.mode = selection, rule, side, mode
        self.compare_batch_size, self.k = selection.compare_batch_size, selection.k
        self.beta, self.num_min = selection.beta, selection.num_min
        self.action_key, self.observation_key = action_key, observation_key
        demo = demo_states if demo_states is not None else torch.zeros(0, 0)
        self.register_buffer("demo_states", demo.detach().clone())
        whitener = selection.whitener
        self.register_buffer("whitener", None if whitener is None else whitener.detach().clone())
        self._nearest = NearestDemos()  # drlr_nearest's search and mu(demo states), cached
        # mean Q'(s'_j, mu(s'_j)) over a demo batch, refreshed once per update round (NaN: not yet);
        # not in the state dict (derived from the weights), but shipped to workers with them
        self.register_buffer("demo_value", torch.full((), float("nan")), persistent=False)
        self.in_keys = list(
            dict.fromkeys([*rl_policy.in_keys, *reference.in_keys, observation_key])
        )
        self.out_keys = [action_key, "ref_selected", "q_ref", "q_rl"]

    def _q(
        self, obs: torch.Tensor, action: torch.Tensor, heads: torch.Tensor | None
    ) -> torch.Tensor:
        q = ensemble_q(self.critic, self.critic_params, obs, action, self.observation_key)
        return min_over_heads(q, self.num_min, heads)

    def _mu(self, obs: torch.Tensor) -> torch.Tensor:
        return reference_action(self.reference, obs, self.observation_key, self.action_key)

    def _pi(self, flat: TensorDictBase, obs: torch.Tensor) -> torch.Tensor:
        """pi's action: under random exploration, for drlr's tanh-Gaussian actor, drawn from its
        network's loc and scale (:meth:`~drlr.modules.tanh_gaussian.TanhGaussianHead.sample`: the
        same numbers as TorchRL's ``rsample``, without the distribution); else through the
        policy module."""
        if exploration_type() is ExplorationType.RANDOM:
            head = self._pi_head()
            if head is not None:
                return head.sample(obs)
        return self.rl_policy(flat.copy()).get(self.action_key)

    def _pi_head(self):
        cached = self.__dict__.get("_pi_head_cache")
        if cached is None or cached[0] is not self.rl_policy:
            cached = (self.rl_policy, TanhGaussianHead.of(self.rl_policy, self.observation_key))
            self.__dict__["_pi_head_cache"] = cached
        return cached[1]

    def _demo_batch_value(self, heads: torch.Tensor | None) -> torch.Tensor:
        """Q'(s'_j, mu(s'_j)) on ``compare_batch_size`` demo states drawn now ``[M]``."""
        idx = torch.randint(
            self.demo_states.shape[0], (self.compare_batch_size,), device=self.demo_states.device
        )
        demo = self.demo_states[idx]
        return self._q(demo, self._mu(demo), heads)

    @torch.no_grad()
    def refresh_demo_value(self) -> None:
        """Recompute the cached demo-side value of the ``drlr`` rules (after an update round).

        The mean of Q'(s'_j, mu(s'_j)) over a demo batch changes only when the target critic
        does, so it is computed once per update round here instead of at every env step; it is a
        buffer, so the collector ships it to the workers with the weights. Other rules: no-op.
        """
        if self.side == DEMO_MEAN and self.mode == "hybrid":
            heads = random_heads(self.critic_params.batch_size[0], self.num_min)
            self.demo_value.copy_(self._demo_batch_value(heads).mean())

    def _reference_values(self, obs, a_ref, heads) -> torch.Tensor | None:
        if self.side == DEMO_MEAN:
            if not bool(torch.isnan(self.demo_value)):
                return self.demo_value.reshape(1)
            return self._demo_batch_value(heads)
        if self.side == NEAREST_DEMOS:
            near, a_near = self._nearest(
                obs, self.demo_states, self.k, self.whitener, self.reference, self._mu
            )
            return self._q(near, a_near, heads)
        if self.side == STATE:
            return self._q(obs, a_ref, heads)
        return None

    def _select(
        self, obs, a_rl, q_rl, heads, pi_rows: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(use_ref, q_ref, action)`` of the rule; rows of ``pi_rows`` (the training episodes pi
        acts alone, :mod:`drlr.selection.pi_episodes`) take pi's action whatever the rule says.
        The ``drlr`` rules compare without mu's action at ``obs``, so on a CPU it is computed only
        when some state takes it."""
        greedy = exploration_type() not in (ExplorationType.RANDOM, None)
        a_ref = None if self.side in DEMO_SIDES else self._mu(obs)
        q_ref_side = self._reference_values(obs, a_ref, heads)
        use_ref, q_ref = select_reference(
            self.rule, q_rl, q_ref_side, beta=self.beta, greedy=greedy
        )
        if pi_rows is not None:
            use_ref = use_ref & ~pi_rows.reshape(use_ref.shape)
        if a_ref is None:
            if obs.device.type == "cpu" and not bool(use_ref.any()):
                return use_ref, q_ref, a_rl
            a_ref = self._mu(obs)
        return use_ref, q_ref, torch.where(use_ref.unsqueeze(-1), a_ref, a_rl)

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        flat = tensordict.select(*self.in_keys).reshape(-1)
        obs = flat.get(self.observation_key)
        a_rl = self._pi(flat, obs)
        n_params = self.critic_params.batch_size[0]
        heads = random_heads(n_params, self.num_min, obs.device)
        q_rl = self._q(obs, a_rl, heads)
        if self.mode == "rl" or self.side == NONE:
            use_ref, q_ref, action = (
                torch.zeros_like(q_rl, dtype=torch.bool),
                torch.full_like(q_rl, float("nan")),
                a_rl,
            )
        else:
            use_ref, q_ref, action = self._select(
                obs, a_rl, q_rl, heads, _pi_episode_rows(tensordict)
            )
        shape = tensordict.shape
        tensordict.set(self.action_key, action.reshape(*shape, action.shape[-1]))
        tensordict.set("ref_selected", use_ref.reshape(*shape, 1))
        tensordict.set("q_ref", q_ref.reshape(*shape, 1))
        tensordict.set("q_rl", q_rl.reshape(*shape, 1))
        return tensordict
