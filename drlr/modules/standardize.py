"""Input standardisation with fixed statistics: (s - mean) / std, the statistics as buffers.

The reference policy mu standardises its inputs with the demo states' statistics
(:mod:`drlr.reference.policy`); ``algo.obs_norm: demo`` gives pi the same first layer
(:func:`drlr.modules.nets.make_sac_actor`). The buffers travel in the state dict, so a checkpoint
or an exported policy carries its own statistics.
"""

from __future__ import annotations

import torch
from torch import nn

# algo.obs_norm: pi's input raw, or standardised with the demo states as mu's is
OBS_NORMS = ("none", "demo")

__all__ = ["Standardize"]


class Standardize(nn.Module):
    """(s - mean) / std with the demo statistics as buffers (saved in the checkpoint)."""

    def __init__(self, obs_dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(obs_dim))
        self.register_buffer("std", torch.ones(obs_dim))

    def fit(self, states: torch.Tensor) -> Standardize:
        """Set mean and std (clamped at 1e-3; 1 for a single state) from ``states`` ``[N, d]``."""
        self.mean.copy_(states.mean(0))
        self.std.copy_(
            states.std(0).clamp_min(1e-3) if states.shape[0] > 1 else torch.ones_like(self.std)
        )
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std
