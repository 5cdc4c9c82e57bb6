"""TorchRL loss modules of drlr and the algorithm factory.

Both losses take their options as one :class:`LossOptions` (``options=``; re-exported from
:mod:`drlr.config.loss_options`). ``make_algorithm(algo_cfg, obs_dim, action_spec, ctx)`` builds the loss, the acting policies and the
optimisers of a method; see :mod:`drlr.losses.factory`. The losses: :class:`DRLRLoss` (SAC with
DRLR's bootstrap selection), :class:`IBRLLoss` (TD3 with IBRL's bootstrap proposal); builders for
``drlr``, ``drlr_td3``, ``ibrl``, ``ibrl_sac`` and ``rlpd`` live in :mod:`drlr.losses.algorithms`.
"""

from drlr.config.loss_options import LossOptions
from drlr.losses import algorithms as _algorithms  # noqa: F401  (registers the builders)
from drlr.losses.contract import SelectionLoss, check_loss
from drlr.losses.drlr import DRLRLoss
from drlr.losses.factory import (
    ALGORITHMS,
    Algorithm,
    BuildContext,
    OptimizerGroup,
    make_algorithm,
    register_algorithm,
)
from drlr.losses.ibrl import IBRLLoss

__all__ = [
    "ALGORITHMS",
    "Algorithm",
    "BuildContext",
    "DRLRLoss",
    "IBRLLoss",
    "LossOptions",
    "OptimizerGroup",
    "SelectionLoss",
    "check_loss",
    "make_algorithm",
    "register_algorithm",
]
