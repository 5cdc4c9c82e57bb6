"""A sweep's grid: the sweep options, the cells (the cartesian product of the swept overrides) and their names."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from drlr import DrlrError
from drlr.files.paths import safe_name

# drlr's own sweep options (not passed to the cells), with the Hydra spellings accepted for them.
OPTIONS = {
    "sweep.dir": None,
    "sweep.jobs": None,
    "sweep.cores": None,
    "sweep.plan_only": False,
    "sweep.launcher": "local",  # local | ray (drlr.sweep.ray: cells as Ray tasks)
    "sweep.address": None,  # ray: null = a local cluster of sweep.jobs CPUs; auto | ray://<head>:10001
}
ALIASES = {
    "hydra.sweep.dir": "sweep.dir",
    "hydra.launcher.n_jobs": "sweep.jobs",
    "hydra/launcher": "sweep.launcher",
}


@dataclass
class Cell:
    """One grid point: its swept overrides, and its run dir name inside the sweep dir."""

    name: str
    overrides: list[str]

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "overrides": list(self.overrides)}


@dataclass
class Grid:
    """The parsed command: common overrides, swept keys and the cells."""

    common: list[str]
    swept: list[str]
    cells: list[Cell]
    options: dict[str, Any] = field(default_factory=dict)


def split_options(args: Sequence[str]) -> tuple[dict[str, Any], list[str]]:
    """(drlr's ``sweep.*`` options, the overrides meant for the cells)."""
    options, rest = dict(OPTIONS), []
    for arg in args:
        key, sep, value = arg.partition("=")
        key = ALIASES.get(key, key)
        if sep and key in OPTIONS:
            options[key] = yaml.safe_load(value) if value else None
        elif key.startswith("sweep."):
            raise DrlrError(f"unknown sweep option {key!r}; known: {', '.join(OPTIONS)}")
        else:
            rest.append(arg)
    return options, rest


def cell_name(values: Sequence[str]) -> str:
    """The run dir name of a cell: its swept values joined by ``-``, filesystem-safe."""
    return "-".join(safe_name(v) or "_" for v in values)


def parse_grid(args: Sequence[str], axis_keys: Sequence[str] = ()) -> Grid:
    """Expand Hydra sweep overrides into cells (cartesian product, command order).

    A single value of a key in ``axis_keys`` (the swept keys of the sweep already recorded in the
    sweep dir) is an axis of one value, so that ``algo=ibrl`` adds cells to a sweep over
    ``algo=drlr,sac`` instead of counting as a common override."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    options, overrides = split_options(args)
    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException as exc:
        raise DrlrError(f"bad sweep override: {str(exc).strip().splitlines()[0]}") from exc
    common, swept, axes = [], [], []
    for override in parsed:
        key = override.get_key_element()
        if key in ("run_dir", "resume"):
            raise DrlrError(
                f"{key}= is set by the sweep for each cell; use sweep.dir=<dir> instead"
            )
        if override.is_sweep_override():
            swept.append(key)
            axes.append([(key, v) for v in override.sweep_string_iterator()])
        elif key in axis_keys:
            swept.append(key)
            axes.append([(key, override.input_line.split("=", 1)[1])])
        else:
            common.append(override.input_line)
    if not axes:
        raise DrlrError("`drlr train -m` needs at least one sweep override, e.g. seed=10,11,12")
    cells = [
        Cell(cell_name([v for _, v in point]), [f"{k}={v}" for k, v in point])
        for point in itertools.product(*axes)
    ]
    if len({c.name for c in cells}) != len(cells):
        raise DrlrError(
            "two cells of the grid get the same run dir name; make the swept values distinct"
        )
    return Grid(common, swept, cells, options)


def default_sweep_dir(grid: Grid) -> Path:
    """``sweeps/<swept keys>-<short hash of the command>``: the same command gives the same dir."""
    import hashlib

    text = yaml.safe_dump({"common": grid.common, "cells": [c.overrides for c in grid.cells]})
    digest = hashlib.sha1(text.encode()).hexdigest()[:8]
    return Path("sweeps") / f"{cell_name(grid.swept)}-{digest}"
