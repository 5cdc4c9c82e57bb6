"""The options of drlr's losses, in one place: :class:`LossOptions`.

:class:`~drlr.losses.DRLRLoss` and :class:`~drlr.losses.IBRLLoss` take one ``LossOptions``
(``options=``) besides their :class:`~drlr.selection.Selection`; :meth:`LossOptions.from_config`
reads it from an ``algo`` config (``configs/algo/*.yaml``, every key commented there), and the
config schema's choices read the allowed values below. So each option's name, default and allowed
values are written here only. Every default is the paper's method (the options beyond the paper
off; ``docs/beyond-the-paper.md``).

Example:
    >>> from drlr.config.loss_options import LossOptions
    >>> LossOptions.from_config({"bc_weight": 1.0, "bc_filter": "none", "rule": "drlr"})
    LossOptions(demos_in_loss=None, demos_in_critic=False, actor_q_reduction='min', bc_weight=1.0, bc_anneal='none', bc_filter='none', bc_target='reference', q_normalize=0.0, actor_rl_weight=1.0)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from drlr import DrlrError

ACTOR_Q_REDUCTIONS = ("min", "mean", "first")  # each loss family allows some of them
BC_ANNEALS = ("none", "selection")
BC_FILTERS = ("q", "none")
BC_TARGETS = ("reference", "demos")


@dataclass(frozen=True)
class LossOptions:
    """How a drlr loss trains, besides its selection rule.

    Attributes:
        demos_in_loss: the demo rows of a mixed batch train every loss term (RLPD); False: they
            only serve the ``drlr`` comparison. None: the loss family's default
            (``demos_train_by_default``: False for SAC, True for TD3 as in IBRL).
        demos_in_critic: the demo rows also train the critic (RLPD's symmetric sampling); the
            actor and temperature stay on the online rows.
        actor_q_reduction: how the actor's Q is reduced over the critics: ``min``, ``mean``
            (RLPD, RED-Q) or TD3's ``first`` critic.
        bc_weight: weight w of the actor's behaviour-cloning term ``loss_bc``
            (:mod:`drlr.losses.actor_terms`); 0 = off.
        bc_anneal: ``none``, or ``selection``: w scaled by the step's reference-selection fraction.
        bc_filter: the BC term's rows: ``q`` (Nair et al.'s Q-filter) or ``none`` (every row with
            a target: plain BC, as TD3+BC).
        bc_target: a* off the demo rows: ``reference`` (mu's action) or ``demos`` (the BC term on
            the demo rows only, the demonstrator's action).
        q_normalize: TD3+BC's alpha: the actor's RL term scaled by alpha / mean|Q|; 0 = off.
        actor_rl_weight: the actor's RL term (SAC's alpha log pi - Q, TD3's -Q) times this; 0
            leaves the BC term alone: the control arm, the same steps without RL's gradient.
    """

    demos_in_loss: bool | None = None
    demos_in_critic: bool = False
    actor_q_reduction: str = "min"
    bc_weight: float = 0.0
    bc_anneal: str = "none"
    bc_filter: str = "q"
    bc_target: str = "reference"
    q_normalize: float = 0.0
    actor_rl_weight: float = 1.0

    @classmethod
    def from_config(cls, algo_cfg: Mapping[str, Any]) -> LossOptions:
        """The options of an ``algo`` config (absent or null keys take the defaults above)."""
        given = {
            f.name: algo_cfg[f.name]
            for f in dataclasses.fields(cls)
            if algo_cfg.get(f.name) is not None
        }
        for name in ("demos_in_loss", "demos_in_critic"):
            if name in given:
                given[name] = bool(given[name])
        for name in ("bc_weight", "q_normalize", "actor_rl_weight"):
            if name in given:
                given[name] = float(given[name])
        return cls(**given)

    @classmethod
    def names(cls) -> frozenset[str]:
        """The options' names (the ``algo`` config keys they are read from)."""
        return frozenset(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes: Any) -> LossOptions:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def check(self, reductions: Sequence[str], has_rule: bool) -> None:
        """One :class:`~drlr.DrlrError` line for the first option out of its allowed values.

        Args:
            reductions: the ``actor_q_reduction`` values the loss family allows.
            has_rule: the loss has a selection rule (``bc_anneal="selection"`` needs one).
        """
        if self.actor_q_reduction not in reductions:
            raise DrlrError(
                f"unknown actor_q_reduction {self.actor_q_reduction!r}: use one of {tuple(reductions)}"
            )
        if self.bc_weight < 0:
            raise DrlrError(
                f"bc_weight must be >= 0 (0 turns the Q-filtered BC term off), got {self.bc_weight}"
            )
        _check_choice("bc_anneal", self.bc_anneal, BC_ANNEALS)
        _check_choice("bc_filter", self.bc_filter, BC_FILTERS)
        _check_choice("bc_target", self.bc_target, BC_TARGETS)
        if self.q_normalize < 0:
            raise DrlrError(f"q_normalize must be >= 0 (0 = off), got {self.q_normalize}")
        if self.actor_rl_weight < 0:
            raise DrlrError(
                f"actor_rl_weight must be >= 0 (0 = BC only), got {self.actor_rl_weight}"
            )
        if self.actor_rl_weight == 0 and self.bc_weight == 0:
            raise DrlrError(
                "actor_rl_weight=0 with bc_weight=0 leaves the actor no loss: set bc_weight > 0 "
                "(the BC-only control) or actor_rl_weight > 0"
            )
        if self.bc_anneal == "selection" and not has_rule:
            raise DrlrError(
                "bc_anneal='selection' needs a selection rule (it scales by the reference-selection fraction)"
            )


def _check_choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise DrlrError(f"unknown {name} {value!r}: use one of {allowed}")
