"""Soft target updates in one fused kernel call.

TorchRL's ``SoftUpdate`` walks the loss's target parameter TensorDicts and calls ``lerp_`` per
group after every gradient step (about 0.2 ms for a twin 256-256 critic on a CPU).
:class:`FusedSoftUpdate` is the same update, theta' <- theta' + tau (theta - theta'), applied by
one ``torch._foreach_lerp_`` over the flat lists of source and target tensors, collected once.
Loading a state dict into the loss copies into the same tensors, so the lists stay valid; call
:meth:`FusedSoftUpdate.reset` after replacing parameter tensors by other objects.
"""

from __future__ import annotations

import torch
from torchrl.objectives import SoftUpdate


class FusedSoftUpdate(SoftUpdate):
    """TorchRL's :class:`~torchrl.objectives.SoftUpdate` with a fused step (see the module docstring)."""

    _pairs: tuple[list[torch.Tensor], list[torch.Tensor]] | None = None

    def reset(self) -> None:
        """Collect the source and target tensors again at the next step."""
        self._pairs = None

    def _collect(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        sources, targets = [], []
        for key, source in self._sources.items():
            target = self._targets.get(f"target_{key}")
            if target.requires_grad:
                raise RuntimeError("the target parameter is part of a graph.")
            flat_target = target.flatten_keys()
            for name, s in source.flatten_keys().items():
                sources.append(s.data)
                targets.append(flat_target.get(name).data)
        return sources, targets

    def step(self) -> None:
        if not self.initialized:
            raise Exception(f"{type(self).__name__} must be initialized (init_()) before step()")
        if self._pairs is None:
            for name in self._target_names:
                getattr(self.loss_module, name)
            self._pairs = self._collect()
        sources, targets = self._pairs
        torch._foreach_lerp_(targets, sources, 1 - self.eps)
