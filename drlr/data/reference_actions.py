"""The reference policy's action at each transition's next state, stored with the transition.

DRLR's bootstrap target (Algorithm 1, lines 12-13) needs mu(s'_j) at the demo next states of
every batch, and mu(s_{i+1}) at the online next states whenever the batch decision picks the
reference; IBRL's (eq. IBRL_target) needs mu(s_{i+1}) at every update. mu is frozen during RL, so
these are a fixed function of the stored next state: computing it once when a transition is
stored (once per frame, in batches of a collection round) instead of at every update that draws
it (128 rows per update, several updates per frame at UTD > 1) gives the losses the same actions
for a fraction of the cost. With the drawer's 5-member BC ensemble that is about 1 ms per update
for each of the two mu passes.

:class:`StoreReferenceActions` writes ``("next", "ref_action")`` into transitions before they
enter the replay buffer and into the demo storage; the losses
(:class:`drlr.losses.bootstrap.BootstrapSelectionMixin`) read it where a batch holds it and compute
mu(s') themselves where it does not (research code with its own replay, runs resumed from a
checkpoint whose replay predates the entry).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from drlr.modules.device import module_device
from drlr.selection import reference_action

NEXT_REF_ACTION = ("next", "ref_action")
NEXT_OBS = ("next", "observation")


ROWS = 128  # rows per reference pass when storing (see reference_actions)


def reference_actions(
    reference: TensorDictModuleBase, obs: torch.Tensor, rows: int = ROWS
) -> torch.Tensor:
    """mu(obs) ``[B, action]`` under deterministic exploration, without gradients.

    Computed ``rows`` states at a time, the last pass padded to ``rows`` by repeating a state: a
    CPU matrix kernel rounds a row differently in a short pass (fewer rows than its block) than
    in a full one, and the losses evaluate mu on full batches (128 rows by default), so a stored
    action equals, bitwise, the one the loss would have computed for the same state.
    """
    n, host = obs.shape[0], obs.device
    obs = obs.to(module_device(reference))  # the same tensor where mu lives there (the CPU)
    with torch.no_grad():
        parts = []
        for start in range(0, n, rows):
            chunk = obs[start : start + rows]
            short = rows - chunk.shape[0]
            if short:
                chunk = torch.cat([chunk, chunk[:1].expand(short, *chunk.shape[1:])], 0)
            parts.append(reference_action(reference, chunk)[: rows - short])
    out = torch.cat(parts, 0) if len(parts) != 1 else parts[0]
    return out.to(host)


def stores_reference_actions(loss) -> bool:
    """Whether ``loss`` bootstraps with mu(s') (a selection rule and a reference policy)."""
    selection = getattr(loss, "selection", None)
    return (
        selection is not None and selection.selects and getattr(loss, "reference", None) is not None
    )


def demo_reference_actions(reference: TensorDictModuleBase, demos: TensorDictBase) -> dict:
    """``{("next", "ref_action"): mu(s')}`` for every demo transition (the demo storage's entry)."""
    return {NEXT_REF_ACTION: reference_actions(reference, demos.get(NEXT_OBS))}


class StoreReferenceActions:
    """Writes ``("next", "ref_action")`` = mu(s') into transitions before they are stored.

    ``enabled`` is switched off for a replay buffer restored without the entry (a checkpoint
    written before it existed): its rows cannot hold it, so the losses compute mu(s') instead.
    """

    def __init__(self, reference: TensorDictModuleBase) -> None:
        self.reference = reference
        self.enabled = True

    @classmethod
    def for_loss(cls, loss) -> StoreReferenceActions | None:
        """The store of a loss that bootstraps with mu(s') (:func:`stores_reference_actions`)."""
        return cls(loss.reference) if stores_reference_actions(loss) else None

    def demo_entries(self, demos: TensorDictBase) -> dict:
        """The demo storage's entry for ``demos`` (:func:`demo_reference_actions`)."""
        return demo_reference_actions(self.reference, demos)

    def __call__(self, transitions: TensorDictBase) -> TensorDictBase:
        if self.enabled:
            obs = transitions.get(NEXT_OBS)
            transitions.set(NEXT_REF_ACTION, reference_actions(self.reference, obs))
        return transitions


def holds_reference_actions(buffer) -> bool:
    """Whether a replay buffer's stored rows hold ``("next", "ref_action")`` (False when empty)."""
    storage = getattr(buffer, "_storage", None)
    if storage is None or not len(storage):
        return False
    rows = storage._storage
    return isinstance(rows, TensorDictBase) and NEXT_REF_ACTION in rows.keys(True, True)
