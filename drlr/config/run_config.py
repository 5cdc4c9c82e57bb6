"""A saved run's ``config.yaml``, as ``resume=<run>`` opens it.

:func:`read_run_config` reads it with one line for a missing or damaged file (never a YAML
traceback). :func:`require_resume_code_allowed` refuses a saved config that names code (imports,
``module:callable`` entries; docs/security.md) unless the caller passed ``allow_code``: the
command line (``drlr train resume=``) and the Python API (:class:`drlr.run.training.TrainingRun`)
both check it before anything of the run is built. :func:`record_resumed_config` rewrites it once
a resumed run is built, so that what the run trains to (a raised ``total_frames``) is what reports
and sweeps read.
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from drlr import DrlrError
from drlr.files.safe_io import require_code_allowed
from drlr.files.yaml_files import read_yaml

FIX = "restore it from a copy of the run"


def read_run_config(run_dir: str | os.PathLike) -> DictConfig:
    """The config saved in ``run_dir`` (not resolved), checked to be a YAML mapping."""
    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise DrlrError(
            f"resume={run_dir}: no config.yaml there; pass a run dir written by `drlr train`"
        )
    read_yaml(path, dict, "config keys", FIX)
    try:  # OmegaConf's own loader: what OmegaConf.save wrote reads back exactly
        return OmegaConf.load(path)
    except (yaml.YAMLError, OmegaConfBaseException) as exc:
        first = next(iter(str(exc).strip().splitlines()), type(exc).__name__)
        raise DrlrError(f"{path}: not readable as a config ({first}): {FIX}") from exc


def require_resume_code_allowed(run_dir: str | os.PathLike, allow_code: bool) -> None:
    """Refuse resuming a run whose saved config names code, unless ``allow_code``."""
    saved = OmegaConf.to_container(read_run_config(run_dir), resolve=False)
    require_code_allowed(saved, Path(run_dir) / "config.yaml", allow_code)


def record_resumed_config(run_dir: str | os.PathLike, cfg: DictConfig) -> None:
    """Save a resumed run's config as its ``config.yaml`` (atomically), ``resume`` left as saved.

    Called once the resumed run is built: a resume refused before then leaves the file as it was.
    """
    path = Path(run_dir) / "config.yaml"
    saved = OmegaConf.load(path)
    updated = OmegaConf.to_container(cfg, resolve=False)
    updated["resume"] = saved.get("resume")
    if updated == OmegaConf.to_container(saved, resolve=False):
        return
    tmp = path.with_name(path.name + ".tmp")
    OmegaConf.save(OmegaConf.create(updated), tmp)
    os.replace(tmp, path)
