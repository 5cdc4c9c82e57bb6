"""Read the YAML files drlr writes (``sweep.yaml``, ``labels.yaml``, ``pending.yaml``, a run's
``config.yaml``) with one line for a damaged one.

:func:`read_yaml` parses with the safe loader (no tags that build Python objects) and checks the
document's top-level type: an empty file, text that is not YAML, or YAML of another shape ends in
a :class:`~drlr.DrlrError` naming the file, what it should hold and how to fix it, never in a
parser traceback.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from drlr import DrlrError

_KINDS = {dict: "a mapping", list: "a list"}


def _found(value: Any) -> str:
    if value is None:
        return "an empty file"
    return f"{_KINDS.get(type(value), f'a {type(value).__name__}')} ({str(value)[:40]!r})"


def _problem(exc: Exception) -> str:
    """What the parser (or the reader) objected to, and where."""
    mark = getattr(exc, "problem_mark", None)
    what = getattr(exc, "problem", None) or next(
        iter(str(exc).strip().splitlines()), type(exc).__name__
    )
    return what if mark is None else f"{what} at line {mark.line + 1}"


def read_yaml(path: str | os.PathLike, kind: type, what: str, fix: str) -> Any:
    """The document in ``path``, a ``kind`` (``dict`` or ``list``) of ``what``; else one line
    ending with ``fix``."""
    path = Path(path)
    try:
        value = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise DrlrError(f"{path}: not readable as YAML ({_problem(exc)}): {fix}") from exc
    if not isinstance(value, kind):
        raise DrlrError(f"{path}: expected {_KINDS[kind]} of {what}, found {_found(value)}: {fix}")
    return value
