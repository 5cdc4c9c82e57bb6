"""Field checks that every demo reader shares (``.npz``, Minari, LeRobot): numeric values,
episode-end flags, and the observation layout a dataset declares against the env's."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from drlr import DrlrError
from drlr.data.obs_layout import Layout, layout_names


def numeric_array(source: str, field: str, value: Any) -> np.ndarray:
    """``value`` as a numeric (bool, integer or float) array, else a one-line error."""
    try:
        arr = np.asarray(value)
    except Exception:  # ragged lists and the like
        arr = np.asarray([], dtype=object)
    if arr.dtype.kind not in "biuf":
        raise DrlrError(
            f"{source}: field '{field}' holds {arr.dtype} values, expected numbers (floats, ints or bools)"
        )
    return arr


def check_flags(source: str, field: str, value: np.ndarray, offset: str = "row") -> None:
    """Episode-end flags must be booleans or 0/1."""
    flat = value.reshape(-1)
    bad = np.flatnonzero(~np.isin(flat, (0, 1)))
    if bad.size:
        raise DrlrError(
            f"{source}: field '{field}' must hold 0/1 (or true/false), {offset} {int(bad[0])} holds {flat[bad[0]].item()!r}"
        )


def check_layout(source: str, declared: Sequence[str] | None, layout: Layout | None) -> None:
    """A flat dataset that names its observation entries must name the env's, in its order."""
    if declared is None:
        return
    declared, expected = [str(k) for k in declared], layout_names(layout)
    if declared != expected:
        raise DrlrError(
            f"{source}: its observations are laid out as [{', '.join(declared)}] but the env "
            f"flattens [{', '.join(expected) or 'a flat vector, no entries'}]: set "
            f"env.obs_keys=[{','.join(declared)}] to train on the demos' layout, or re-record them"
        )
