"""Which raw-PyTorch floor an algorithm is timed against, read from the algorithm registry.

bench keeps no list of algorithm names. An algo's floor follows from what ``drlr train`` builds
for it (:func:`loss_family`): the algo config is composed, the registry's builder
(:func:`drlr.losses.make_algorithm`) builds it on tiny networks, and two facts of the result
decide:

- the loss family: a TorchRL ``SACLoss`` (``DRLRLoss``) or ``TD3Loss`` (``IBRLLoss``);
- whether the loss holds a frozen reference policy mu (a selection rule acting or bootstrapping
  with it).

==============  ============  ==============================================================
loss family     reference     floor
==============  ============  ==============================================================
SAC             no            ``floor_sac`` (``sac``, ``rlpd``)
SAC             yes           ``floor_drlr`` (``drlr``, ``drlr_qfilter``, ``ibrl_sac``)
TD3             no            ``floor_td3`` (``td3``)
TD3             yes           ``floor_ibrl`` (``ibrl``, ``drlr_td3``)
==============  ============  ==============================================================

``floor_drlr`` does DRLR's batch rule. ``ibrl_sac``'s per-row rule costs the same target-critic
passes per update (Q' at mu(s') and at pi(s') on the online next states, mu(s') read from the
stored transition) as DRLR's while mu wins, less the 128 demo rows' pass, so ``floor_drlr`` is
its closest floor; ``drlr_qfilter`` adds the Q-filtered BC term and the demo rows in the critic,
which the floor does not do: its ratio counts that maths as cost, as ``rlpd``'s UTD 20 does
against ``floor_sac``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from drlr import DrlrError
from drlr.bench.overrides import compose_for


@dataclass(frozen=True)
class Floor:
    """A floor program: its module (``python -m``), the algo config it reads, extra arguments."""

    module: str
    algo: str
    args: tuple[str, ...] = ()


FLOORS = {
    "floor_sac": Floor("drlr.bench.floors.sac", "sac"),
    "floor_drlr": Floor("drlr.bench.floors.drlr", "drlr"),
    "floor_td3": Floor("drlr.bench.floors.td3", "td3"),
    "floor_ibrl": Floor("drlr.bench.floors.td3", "ibrl", ("--reference",)),
}
# (loss family, holds a reference policy) -> floor
BY_FAMILY = {
    ("sac", False): "floor_sac",
    ("sac", True): "floor_drlr",
    ("td3", False): "floor_td3",
    ("td3", True): "floor_ibrl",
}
_TINY = 2  # observation size and hidden width of the probe build


@cache
def loss_family(algo: str) -> tuple[str, bool]:
    """``(family, uses_reference)`` of ``algo`` as ``drlr train`` builds it (module docstring).

    The default env's config, networks ``_TINY`` wide, random demo states and, where the algo
    config asks for one (``uses_reference``), an untrained reference policy, as ``drlr train``
    passes the trained one. The global RNG is left as it was.
    """
    import torch
    from torchrl.data import Bounded
    from torchrl.objectives import SACLoss, TD3Loss

    from drlr.config.compose import plain
    from drlr.losses import BuildContext, make_algorithm
    from drlr.modules.nets import make_deterministic_actor

    cfg = compose_for("pendulum", algo)
    algo_cfg = plain(cfg.algo)
    for net in ("actor_net", "critic_net"):
        algo_cfg[net] = {**(algo_cfg.get(net) or {}), "hidden": [_TINY]}
    spec = Bounded(-torch.ones(1), torch.ones(1), (1,))
    with torch.random.fork_rng():
        reference = (
            make_deterministic_actor(_TINY, spec) if algo_cfg.get("uses_reference") else None
        )
        ctx = BuildContext(
            task_defaults=plain(cfg.env.get("task_defaults") or {}),
            demo_states=torch.randn(8, _TINY),
            reference=reference,
        )
        loss = make_algorithm(algo_cfg, _TINY, spec, ctx).loss
    if isinstance(loss, SACLoss):
        family = "sac"
    elif isinstance(loss, TD3Loss):
        family = "td3"
    else:
        raise DrlrError(
            f"drlr bench has no floor for algo {algo!r}: its loss {type(loss).__name__} is "
            "neither a SAC nor a TD3 loss"
        )
    return family, getattr(loss, "reference", None) is not None


def floor_of(algo: str) -> str:
    """The floor ``algo`` is timed against (module docstring); a DrlrError for an unknown algo."""
    return BY_FAMILY[loss_family(algo)]
