"""pi's reparameterised tanh-Gaussian sample and log-prob, straight from its network.

TorchRL's SAC loss draws pi's actions through ``ProbabilisticActor.get_dist``: the actor's
``TensorDictModule`` writes ``loc`` and ``scale`` into a TensorDict, a ``TanhNormal`` (a
``TransformedDistribution`` of an ``Independent(Normal)`` through TorchRL's safe tanh and an affine
map to the action box) is built, then sampled and scored. On a CPU, for the small MLPs of this
field, that machinery costs more than the network (about 0.6 ms against 0.25 ms for 128 rows).
:class:`TanhGaussianHead` runs the actor's own network on the observation tensor and applies the
same operations in the same order:

.. math::

    u = \\mathrm{loc} + \\varepsilon\\, \\mathrm{scale},\\ \\varepsilon \\sim \\mathcal N(0, I),
    \\qquad a = c + h \\tanh(u),

    \\log \\pi(a \\mid s) = \\sum_i \\log \\mathcal N(u_i; \\mathrm{loc}_i, \\mathrm{scale}_i)
        - \\sum_i \\bigl(2(\\log 2 - u_i - \\mathrm{softplus}(-2 u_i)) + \\log |h_i|\\bigr)

with c, h the centre and half-range of the action box (no affine map for the box [-1, 1], as
TorchRL). The same random numbers are drawn (one ``randn_like`` of loc's shape) and the result is
bitwise TorchRL's (``tests/test_lean_loss.py``). It reads the network's parameters in place, so it
sees every optimiser step; it is used only for actors it recognises (:meth:`TanhGaussianHead.of`),
anything else keeps TorchRL's path.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torchrl.modules import ProbabilisticActor, TanhNormal
from torchrl.modules.distributions.utils import safetanh_noeps

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
LOG2 = math.log(2.0)


class TanhGaussianHead:
    """``head(obs) -> (action, log_prob)``: a reparameterised sample of the tanh-Gaussian actor.

    Gradients flow to the actor's parameters through ``action`` and ``log_prob`` as with
    TorchRL's ``rsample``. Build it with :meth:`of`.
    """

    def __init__(self, net: torch.nn.Module, low: torch.Tensor, high: torch.Tensor) -> None:
        self.net = net
        self.affine = bool((high != 1.0).any() or (low != -1.0).any())
        self.center, self.half = (high + low) / 2, (high - low) / 2
        self.log_half = self.half.abs().log()

    @classmethod
    def of(
        cls, actor: TensorDictModuleBase, obs_key: str = "observation"
    ) -> TanhGaussianHead | None:
        """The head of a TorchRL ``ProbabilisticActor`` over ``TanhNormal`` whose first module
        maps ``obs_key`` to ``(loc, scale)`` (:func:`drlr.modules.nets.make_sac_actor`); None otherwise."""
        if not isinstance(actor, ProbabilisticActor) or len(actor.module) != 2:
            return None
        params_module, dist_module = actor.module[0], actor.module[1]
        kwargs = dict(getattr(dist_module, "distribution_kwargs", {}) or {})
        if (
            getattr(dist_module, "distribution_class", None) is not TanhNormal
            or not set(kwargs) <= {"low", "high"}
            or list(dist_module.in_keys) != ["loc", "scale"]
            or not isinstance(params_module, TensorDictModule)
            or list(params_module.in_keys) != [obs_key]
            or list(params_module.out_keys) != ["loc", "scale"]
        ):
            return None
        low = torch.as_tensor(kwargs.get("low", -1.0), dtype=torch.get_default_dtype())
        high = torch.as_tensor(kwargs.get("high", 1.0), dtype=torch.get_default_dtype())
        return cls(params_module.module, low, high)

    def _squash(self, u: torch.Tensor) -> torch.Tensor:
        action = safetanh_noeps(u)
        if self.affine:
            action = self.center.to(u.device) + self.half.to(u.device) * action
        return action

    def sample(self, obs: torch.Tensor) -> torch.Tensor:
        """The action alone (acting under random exploration: TorchRL's ``rsample``, the same
        random draw, no log-prob)."""
        loc, scale = self.net(obs)
        return self._squash(loc + torch.randn_like(loc) * scale)

    def __call__(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, scale = self.net(obs)  # TorchRL's operations, in TorchRL's order (autograd sums alike)
        u = loc + torch.randn_like(loc) * scale
        action = self._squash(u)
        log_normal = -((u - loc) ** 2) / (2 * scale**2) - scale.log() - LOG_SQRT_2PI
        log_det = 2 * (LOG2 - u - F.softplus(-2 * u))
        if self.affine:
            log_det = log_det + self.log_half.to(u.device).expand_as(log_det)
        return action, log_normal.sum(-1) - log_det.sum(-1)
