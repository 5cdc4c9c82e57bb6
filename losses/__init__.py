"""TorchRL loss modules of drlr and the algorithm factory.

``make_algorithm(algo_cfg, obs_dim, action_spec, ctx)`` builds the loss, the acting policies and the
optimisers of a method; see :mod:`drlr.losses.factory`.
"""

from drlr.losses.factory import (
    ALGORITHMS,
    Algorithm,
    BuildContext,
    OptimizerGroup,
    make_algorithm,
    register_algorithm,
)

__all__ = ["ALGORITHMS", "Algorithm", "BuildContext", "OptimizerGroup", "make_algorithm", "register_algorithm"]
