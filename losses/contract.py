"""What the run layer reads from an algorithm's loss: the loss contract.

Every method's ``Algorithm.loss`` is a TorchRL ``LossModule`` whose forward returns ``loss_*``
entries (the keys of its :class:`~drlr.losses.factory.OptimizerGroup` s) and writes the
``td_error`` priority into the batch. Beyond that, the run layer reads some attributes, each only
where a feature of the run uses it. The protocols below write them down; drlr's losses
(:class:`~drlr.losses.DRLRLoss`, :class:`~drlr.losses.IBRLLoss`) meet all of them
(:class:`SelectionLoss`), and :func:`check_loss` checks a built algorithm once, when the run
builds it (:func:`drlr.run.assembly.build_algorithm`), so a loss of a user's own that lacks one
ends in one line instead of an ``AttributeError`` mid-run.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.objectives import LossModule

from drlr import DrlrError
from drlr.config.loss_options import LossOptions
from drlr.selection import Selection


@runtime_checkable
class SkipsActorTerms(Protocol):
    """The gradient stepper (:mod:`drlr.run.updates`) sets ``skip_actor_terms`` on the steps whose
    actor (and temperature) optimisers do not step (TD3's delayed actor, UTD > 1); the loss then
    leaves the entries ``actor_output_keys`` out of its output (they are not computed)."""

    actor_output_keys: tuple[str, ...]
    skip_actor_terms: bool


@runtime_checkable
class DeterministicActor(Protocol):
    """pi's deterministic action through the trainable parameters ``actor_network_params``:
    fitted to mu before RL (``algo.pretrain_steps``, :mod:`drlr.run.actor_pretrain`)."""

    actor_network_params: TensorDictBase

    def deterministic_action(self, tensordict: TensorDictBase) -> torch.Tensor: ...


@runtime_checkable
class HoldsReference(Protocol):
    """The selection and the frozen reference mu the loss bootstraps with: where
    ``selection.selects``, the replay stores mu(s') once per transition
    (:mod:`drlr.data.reference_actions`) and ``drlr eval policy=reference`` evaluates mu."""

    selection: Selection
    reference: TensorDictModuleBase | None


@runtime_checkable
class SelectionLoss(SkipsActorTerms, DeterministicActor, HoldsReference, Protocol):
    """Everything above, and the loss's :class:`~drlr.config.loss_options.LossOptions`: drlr's
    losses."""

    options: LossOptions


def check_loss(loss: Any, algo_cfg: Mapping[str, Any]) -> None:
    """Check ``loss`` against the contract parts that the run of ``algo_cfg`` uses (one line)."""
    name = algo_cfg.get("name", "?")
    if not isinstance(loss, LossModule):
        raise DrlrError(
            f"algo {name!r}: its loss is a {type(loss).__name__}, not a TorchRL LossModule "
            "(docs/architecture.md, the loss contract)"
        )
    needs = []
    if hasattr(loss, "actor_output_keys"):
        needs.append(SkipsActorTerms)
    if int(algo_cfg.get("pretrain_steps") or 0) > 0:
        needs.append(DeterministicActor)
    if algo_cfg.get("uses_reference"):
        needs.append(HoldsReference)
    for protocol in needs:
        if not isinstance(loss, protocol):
            missing = [a for a in _members(protocol) if not hasattr(loss, a)]
            raise DrlrError(
                f"algo {name!r}: its loss {type(loss).__name__} lacks {', '.join(missing)} "
                f"({protocol.__name__}, docs/architecture.md, the loss contract)"
            )


def _members(protocol: type) -> list[str]:
    """The attribute names a protocol declares (its annotations and methods)."""
    names = dict.fromkeys(getattr(protocol, "__annotations__", {}))
    names.update(dict.fromkeys(k for k, v in vars(protocol).items() if callable(v) and k[0] != "_"))
    return list(names)
