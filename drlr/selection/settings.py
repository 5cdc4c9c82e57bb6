"""The settings of a selection between pi and mu, in one place: :class:`Selection`.

The losses (:class:`~drlr.losses.DRLRLoss`, :class:`~drlr.losses.IBRLLoss`) and the acting
:class:`~drlr.selection.ActionSelector` take one ``Selection`` (or just ``rule=...``) instead of
six keyword arguments each, and :meth:`Selection.from_config` reads it from an ``algo`` config
(``configs/algo/*.yaml``: ``rule``, ``compare_batch_size``, ``k``, ``beta``, ``num_min``), so every
default below is set here only.

Example:
    >>> from drlr.selection import Selection
    >>> Selection.from_config({"rule": "ibrl_soft", "beta": 3.0})
    Selection(rule='ibrl_soft', compare_batch_size=128, k=5, beta=3.0, num_min=2, whitener=None)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch

from drlr.selection.registry import DEMO_SIDES, NONE, get_rule

CONFIG_KEYS = ("rule", "compare_batch_size", "k", "beta", "num_min")


@dataclass(frozen=True, eq=False)
class Selection:
    """How pi and mu are compared (:mod:`drlr.selection.rules` has the rules' equations).

    Attributes:
        rule: a registered rule (:func:`~drlr.selection.rule_names`): ``drlr`` (the paper's batch
            rule), ``drlr_per_sample``, ``drlr_nearest``, ``ibrl``, ``ibrl_soft``, ``none``.
        compare_batch_size: demo states drawn for the demo-side mean when the batch holds no demo
            rows (acting: per env step; a loss: per update).
        k: ``drlr_nearest``'s number of nearest demo states per state.
        beta: ``ibrl_soft``'s Boltzmann inverse temperature.
        num_min: Q' is the min over a random subset of this many target critics (all if fewer).
        whitener: ``drlr_nearest`` with the Mahalanobis metric: the demo precision's Cholesky
            factor (:class:`drlr.diagnostics.DemoGaussian`); None = Euclidean.
    """

    rule: str = "drlr"
    compare_batch_size: int = 128
    k: int = 5
    beta: float = 10.0
    num_min: int = 2
    whitener: torch.Tensor | None = None

    @classmethod
    def from_config(
        cls, algo_cfg: Mapping[str, Any], whitener: torch.Tensor | None = None
    ) -> Selection:
        """The selection of an ``algo`` config (absent or null keys take the defaults above)."""
        given = {key: algo_cfg[key] for key in CONFIG_KEYS if algo_cfg.get(key) is not None}
        return cls(**given, whitener=whitener)

    @classmethod
    def of(cls, selection: Selection | None, rule: str | None, default_rule: str) -> Selection:
        """What a loss or selector was given: ``selection`` (else the defaults with
        ``default_rule``), its rule replaced by ``rule`` when that is given."""
        base = selection if selection is not None else cls(rule=default_rule)
        return base if rule is None else base.replace(rule=rule)

    @property
    def side(self) -> str:
        """The rule's reference side (:data:`~drlr.selection.registry.SIDES`): the one place a
        rule's name is turned into what it compares with; callers compare sides, not names."""
        return get_rule(self.rule).side

    @property
    def selects(self) -> bool:
        """The rule chooses between pi and mu (its side is not ``none``)."""
        return self.side != NONE

    @property
    def needs_demo_states(self) -> bool:
        """The rule's reference side is computed on demo states (``drlr``, ``drlr_nearest``)."""
        return self.side in DEMO_SIDES

    def replace(self, **changes: Any) -> Selection:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)
