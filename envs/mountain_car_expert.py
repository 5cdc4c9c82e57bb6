"""Scripted expert for gymnasium's MountainCarContinuous-v0: energy pumping.

The engine is too weak to climb straight to the flag; pushing along the velocity (full force in the
direction of motion, right when at rest) pumps energy into the swing and reaches the flag in about
a hundred steps from any start. ``noise`` adds clipped Gaussian noise (degraded demos).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from drlr import DrlrError


class MountainCarExpert(TensorDictModuleBase):
    """Reads ``observation`` = [position, velocity], writes ``action`` = sign(velocity) (+ noise).

    Picklable (no closures), seeded by its own generator, batched over any leading dims.
    """

    in_keys = ["observation"]
    out_keys = ["action"]

    def __init__(self, env: EnvBase | None = None, noise: float = 0.0, seed: int = 0) -> None:
        super().__init__()
        if noise < 0:
            raise DrlrError(f"expert noise must be >= 0, got {noise}")
        low, high = torch.tensor([-1.0]), torch.tensor([1.0])
        if env is not None:
            space = env.action_spec_unbatched.space
            low, high = space.low.float(), space.high.float()
        self.register_buffer("low", low)
        self.register_buffer("high", high)
        self.noise, self.seed = float(noise), int(seed)
        self._generator: torch.Generator | None = None

    def _gen(self) -> torch.Generator:
        if self._generator is None:
            self._generator = torch.Generator().manual_seed(self.seed)
        return self._generator

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_generator"] = None  # re-seeded on first use in the receiving process
        return state

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        velocity = tensordict.get("observation")[..., 1:2]
        action = torch.where(velocity >= 0, self.high, self.low).expand(
            *velocity.shape[:-1], self.high.shape[-1]
        )
        if self.noise:
            action = action + self.noise * torch.randn(action.shape, generator=self._gen())
        tensordict.set("action", torch.maximum(torch.minimum(action, self.high), self.low))
        return tensordict
