"""A documented speed patch for tensordict 0.14: ``TensorDict.from_any`` on plain tensors.

Every ``TensorDictModule`` output goes through ``TensorDict.from_any``. For a plain tensor,
tensordict 0.14.3 walks its list of convertible types and, before returning the tensor unchanged,
probes for pandas with ``importlib.util.find_spec("pandas")``: a file-system search on every
module output (9 per SAC update, 15 per DRLR update; about 0.1-0.3 ms each on a 2-core CPU).
:func:`apply` makes ``from_any`` return a ``torch.Tensor`` at once, which is what the original
returns for it; every other input takes the original path. It is applied on ``import drlr`` and
is idempotent; ``DRLR_NO_TENSORDICT_PATCH=1`` turns it off.
"""

from __future__ import annotations

import os

import torch
from tensordict import TensorDictBase

_PATCHED = "_drlr_tensor_fast_path"


def apply() -> bool:
    """Install the fast path; returns whether it is installed."""
    if os.environ.get("DRLR_NO_TENSORDICT_PATCH") == "1":
        return False
    original = TensorDictBase.__dict__["from_any"].__func__
    if getattr(original, _PATCHED, False):
        return True

    def from_any(cls, obj, **kwargs):
        if type(obj) is torch.Tensor or type(obj) is torch.nn.Parameter:
            return obj
        return original(cls, obj, **kwargs)

    setattr(from_any, _PATCHED, True)
    from_any.__doc__ = original.__doc__
    TensorDictBase.from_any = classmethod(from_any)
    return True
