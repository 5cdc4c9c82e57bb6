"""Modules a run imports for what they register: ``algo.imports`` (and ``env.imports``).

A research user's selection rule (``register_rule``) or algorithm builder (``register_algorithm``)
lives in their own module. ``algo.imports=[my_rules]`` names it; drlr imports it in every process
that needs the registry, before the config is checked:

- the trainer: when a config is composed (:func:`drlr.config.compose.compose`, so the schema
  sees the new rule) and when a saved run is opened (:func:`drlr.run.assembly.build_agent`:
  ``drlr eval``, ``drlr export``);
- every collector worker: :class:`drlr.envs.EnvFactory` imports them before it makes the env.

The module must be importable there (installed, or on ``PYTHONPATH``). Imported modules are code:
a run whose saved config names them is opened only with ``allow_code=true``
(:func:`drlr.files.safe_io.require_code_allowed`, docs/security.md).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from typing import Any

from drlr import DrlrError


def import_modules(modules: Sequence[str] | str | None, key: str) -> None:
    """Import each module of the config list ``key``, or end with one line saying why not."""
    if isinstance(modules, str):
        raise DrlrError(f"{key} must be a list of modules, got {modules!r}: use [{modules}]")
    for module in modules or ():
        import_module(str(module), key)


def import_module(module: str, what: str) -> None:
    """Import ``module``; a failure is one :class:`~drlr.DrlrError` line naming ``what``."""
    try:
        importlib.import_module(module)
    except ImportError as exc:
        raise DrlrError(
            f"{what}: cannot import {module!r} ({type(exc).__name__}: {exc}); install it or put "
            "it on PYTHONPATH"
        ) from exc


def algo_imports(cfg: Mapping[str, Any]) -> tuple[str, ...]:
    """The ``algo.imports`` of a run config (empty when the key is absent)."""
    algo = cfg.get("algo") or {}
    modules = algo.get("imports") or ()
    return (modules,) if isinstance(modules, str) else tuple(str(m) for m in modules)


def import_run_modules(cfg: Mapping[str, Any]) -> None:
    """Import the run config's ``algo.imports`` (see the module docstring)."""
    algo = cfg.get("algo") or {}
    import_modules(algo.get("imports"), "algo.imports")
