"""The overrides a plain ``drlr train`` run was started with, read back from its ``config.yaml``.

A sweep records each cell's overrides; a run started by hand does not. So that such a run is
labelled by what makes it a different method (``drlr_plus bc_weight=5``, not ``drlr_plus``),
its ``algo`` and ``ref`` sections are compared with the defaults of the same algo and reference
kind, composed afresh. Only keys present on both sides count: a key the code has added or removed
since the run cannot say how the run was started.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import yaml

from drlr import DrlrError


def run_overrides(config: dict[str, Any]) -> list[str]:
    """``algo.<key>=<value>`` for each algo key that differs from the algo's defaults, then
    ``ref=<kind>`` where the reference kind is not the algo's default, then ``ref.<key>=<value>``;
    nested keys are dotted. An algo that no config names (research code) gives no overrides."""
    algo, ref = config.get("algo") or {}, config.get("ref") or {}
    try:
        default_algo, default_ref, default_kind = _defaults(str(algo.get("name")), ref.get("kind"))
    except DrlrError:
        return []
    out = [f"algo.{k}={v}" for k, v in _differences(algo, default_algo)]
    if ref.get("kind") != default_kind:
        out.append(f"ref={ref.get('kind')}")
    out += [f"ref.{k}={v}" for k, v in _differences(ref, default_ref) if k != "kind"]
    return out


@lru_cache(maxsize=32)
def _defaults(algo_name: str, ref_kind: str | None) -> tuple[dict, dict, str | None]:
    from omegaconf import OmegaConf

    from drlr.config import compose

    base = compose([f"algo={algo_name}"])
    chosen = compose([f"algo={algo_name}", f"ref={ref_kind}"]) if ref_kind else base
    return (
        OmegaConf.to_container(chosen.algo, resolve=True),
        OmegaConf.to_container(chosen.ref, resolve=True),
        base.ref.get("kind"),
    )


def _differences(run: dict, default: dict, prefix: str = "") -> list[tuple[str, str]]:
    """(dotted key, value as an override writes it) where ``run`` and ``default`` disagree."""
    out = []
    for key in (k for k in run if k in default):
        mine, theirs = run[key], default[key]
        if isinstance(mine, dict) and isinstance(theirs, dict):
            out += _differences(mine, theirs, f"{prefix}{key}.")
        elif mine != theirs:
            out.append((f"{prefix}{key}", _value(mine)))
    return out


def _value(value: Any) -> str:
    return (
        yaml.safe_dump(value, default_flow_style=True, width=10**6)
        .strip()
        .removesuffix("...")
        .strip()
    )
