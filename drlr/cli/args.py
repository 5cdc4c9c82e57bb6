"""Argument helpers shared by the ``drlr`` verbs."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import yaml

from drlr import DrlrError

EXIT_BAD_INPUT = 2


def parse_pairs(
    args: Sequence[str],
    allowed: dict[str, Any],
    command: str,
    passthrough: tuple[str, ...] = ("env.", "+env."),
) -> tuple[dict[str, Any], list[str]]:
    """``key=value`` arguments -> (values for ``allowed`` keys, pass-through Hydra overrides)."""
    values, env_overrides = dict(allowed), []
    for arg in args:
        key, sep, raw = arg.partition("=")
        if not sep:
            raise DrlrError(f"bad argument {arg!r}: use key=value")
        if key.startswith(passthrough):
            env_overrides.append(arg)
        elif key in allowed:
            values[key] = yaml.safe_load(raw) if raw else None
        else:
            raise DrlrError(
                f"unknown key {key!r}; known keys: {', '.join([*sorted(allowed), *(p + '<key>' for p in passthrough)])}"
            )
    return values, env_overrides
