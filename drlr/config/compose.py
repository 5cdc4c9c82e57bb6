"""Compose the run config from the packaged Hydra config tree and command-line overrides.

The tree lives in :mod:`drlr.configs` (``train.yaml`` plus the groups ``env/``, ``algo/``,
``collector/``, ``logger/``, ``ref/``). Overrides use Hydra's syntax (``algo=drlr``,
``collector.num_workers=4``, ``+algo.new_key=1`` to add a key). Unknown keys and groups raise a
:class:`~drlr.DrlrError` with one line naming the key. ``resume=<run dir>`` starts from the config
saved in that run and applies the other overrides on top of it. Every composed config is then
checked against the typed schema of :mod:`drlr.config.schema` (types, ranges, choices, cross-key
rules) before anything reads or writes a file.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf, read_write
from omegaconf.errors import OmegaConfBaseException

from drlr import DrlrError
from drlr.config.code_imports import import_run_modules
from drlr.config.schema import validate_config


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _explain(exc: BaseException) -> str:
    """One line for a Hydra composition error: the bad key or choice, and what would be valid."""
    lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
    first = lines[0] if lines else type(exc).__name__
    match = re.search(r"Could not override '([^']+)'", first)
    if match:
        key = match.group(1)
        return f"unknown config key '{key}': check its spelling against configs/train.yaml, or add it with +{key}=<value>"
    match = re.search(r"Could not find '([^'/]+)/([^']+)'", first)
    if match:
        group, choice = match.groups()
        text = str(exc)
        block = text.split("Available options", 1)[-1].split("Config search path", 1)[0]
        options = [ln.strip() for ln in block.splitlines()[1:] if ln.strip()]
        return f"unknown {group} '{choice}': choose one of {', '.join(options)}"
    return first


def compose(overrides: Sequence[str] = (), config_name: str = "train") -> DictConfig:
    """The resolved config for ``overrides`` (Hydra override strings)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException

    overrides = list(overrides)
    resume = next((o.split("=", 1)[1] for o in overrides if o.startswith("resume=")), None)
    if resume:
        return _resume_config(resume, [o for o in overrides if not o.startswith("resume=")])
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module("drlr.configs", version_base=None):
            cfg = hydra_compose(config_name=config_name, overrides=overrides)
    except (HydraException, OmegaConfBaseException) as exc:
        raise DrlrError(_explain(exc)) from exc
    finally:
        GlobalHydra.instance().clear()
    OmegaConf.set_struct(cfg, True)
    import_run_modules(cfg)  # a user's rules, before the schema reads the registry
    validate_config(cfg)
    return cfg


def _resume_config(run_dir: str, overrides: list[str]) -> DictConfig:
    from drlr.config.run_config import read_run_config

    cfg = read_run_config(run_dir)
    OmegaConf.set_struct(cfg, True)
    for override in overrides:
        key, sep, value = override.partition("=")
        if not sep:
            raise DrlrError(f"bad override {override!r}: use key=value")
        if "." not in key and key in ("env", "algo", "collector", "logger", "ref"):
            raise DrlrError(
                f"resume: the group {key!r} cannot change when resuming; start a new run instead"
            )
        try:
            OmegaConf.update(
                cfg, key.lstrip("+"), yaml.safe_load(value), force_add=key.startswith("+")
            )
        except OmegaConfBaseException as exc:
            raise DrlrError(f"bad config override {override!r}: {_first_line(exc)}") from exc
    with read_write(cfg):
        cfg.resume = run_dir
    import_run_modules(cfg)
    validate_config(cfg)
    return cfg


def plain(cfg: Any) -> Any:
    """A resolved OmegaConf node as plain Python containers."""
    return OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
