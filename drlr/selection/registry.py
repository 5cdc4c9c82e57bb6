"""The registry of selection rules: one entry per rule, read by the config schema, the losses'
bootstrap, the acting :class:`~drlr.selection.selector.ActionSelector` and the exporter.

A rule is a :class:`Rule`: its name, the *reference side* it compares Q'(s_i, pi(s_i)) with (which
the selector and the losses know how to compute), and a pure tensor function that makes the
choice. A new rule whose reference side is one of :data:`SIDES` is one function and one
:func:`register_rule` call, in any module imported before the run is built::

    import torch
    from drlr.selection import Rule, register_rule

    def always_mu(q_rl, q_ref, **_):
        return torch.ones_like(q_rl, dtype=torch.bool), q_ref

    register_rule(Rule("always_mu", side="state", choose=always_mu))
    # then: drlr train algo=ibrl_sac algo.rule=always_mu (from Python, or a module the run imports)

``choose(q_rl, q_ref, *, rl_weight, ref_weight, beta, greedy)`` returns ``(use_ref [B] bool,
q_ref_cmp [B])``: which states take mu's action, and the reference value each was compared with
(see :func:`drlr.selection.rules.select_reference` for the arguments).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from drlr import DrlrError

# The reference sides: what a rule compares Q'(s_i, pi(s_i)) with.
NONE = "none"  # nothing: the RL policy always acts
DEMO_MEAN = "demo_mean"  # Q'(s'_j, mu(s'_j)) on a batch of demo states (one value; cached)
NEAREST_DEMOS = "nearest_demos"  # Q'(s'_k, mu(s'_k)) on each state's k nearest demo states [B, k]
STATE = "state"  # Q'(s_i, mu(s_i)) at the states at hand [B]
SIDES = (NONE, DEMO_MEAN, NEAREST_DEMOS, STATE)
DEMO_SIDES = (DEMO_MEAN, NEAREST_DEMOS)  # the sides that need demo states

Choose = Callable[..., tuple[torch.Tensor, torch.Tensor]]


@dataclass(frozen=True)
class Rule:
    """A selection rule.

    Args:
        name: the ``algo.rule`` value.
        side: one of :data:`SIDES`.
        choose: the choice (see the module docstring).
        keys: the ``algo`` config keys the rule reads besides ``rule`` (documentation).
        exportable: its deterministic choice is ``q_ref > q_rl`` per state, which the exported
            hybrid file implements (``drlr export policy=hybrid``).
    """

    name: str
    side: str
    choose: Choose
    keys: tuple[str, ...] = ()
    exportable: bool = False

    @property
    def needs_demo_states(self) -> bool:
        return self.side in DEMO_SIDES


_RULES: dict[str, Rule] = {}


def register_rule(rule: Rule) -> Rule:
    """Add ``rule`` to the registry; a name already taken or an unknown side is refused."""
    if rule.side not in SIDES:
        raise DrlrError(f"rule {rule.name!r}: unknown side {rule.side!r}, choose one of {SIDES}")
    if rule.name in _RULES and _RULES[rule.name] != rule:
        raise DrlrError(f"a selection rule named {rule.name!r} is already registered")
    _RULES[rule.name] = rule
    return rule


def rule_names() -> tuple[str, ...]:
    """The registered rules' names, in registration order."""
    return tuple(_RULES)


def get_rule(name: str) -> Rule:
    """The registered rule ``name``, or a one-line :class:`DrlrError`."""
    rule = _RULES.get(name)
    if rule is None:
        raise DrlrError(f"unknown selection rule {name!r}: choose one of {list(_RULES)}")
    return rule
