"""Whether a device is the CPU, and the device a module's tensors live on (:mod:`drlr.run.placement` moves them there)."""

from __future__ import annotations

import torch
from torch import nn


def on_cpu(device: torch.device | str) -> bool:
    """Whether ``device`` is the CPU (where drlr moves nothing: :mod:`drlr.run.placement`)."""
    return torch.device(device).type == "cpu"


def module_device(module: nn.Module) -> torch.device:
    """The device of a module's first parameter or buffer (the CPU for one that holds none)."""
    for tensor in (*module.parameters(), *module.buffers()):
        return tensor.device
    return torch.device("cpu")
