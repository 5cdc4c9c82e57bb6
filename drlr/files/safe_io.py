"""Open files from runs, checkpoints and references without executing code from them.

A ``.pt`` file is a pickle, and unpickling runs whatever callables the file names. drlr therefore
reads every ``.pt`` it did not just write with ``torch.load(weights_only=True)``: PyTorch's
restricted unpickler builds only tensors, numbers, strings, ``None`` and lists, tuples and dicts
of them, and refuses any other Python object before calling it. The only addition is
:data:`LEGACY_NUMPY_GLOBALS` (plain numeric NumPy arrays), which checkpoints written before drlr
stored its RNG state without NumPy contain. See ``docs/security.md``.

Config values that *name* code (``module:attr`` strings, ``imports`` lists, Hydra ``_target_``)
are listed by :func:`code_entries`; a run opened by ``drlr eval`` or ``drlr train resume=`` may
only import them when the user passes ``allow_code=true`` (:func:`require_code_allowed`).
"""

from __future__ import annotations

import json
import os
import pickle
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from drlr import DrlrError

# Rebuilding a numeric ndarray calls nothing but NumPy's array constructor; its element objects
# (for an object dtype) still go through the restricted unpickler. The NumPy 1 names of the same
# functions are allowed too, for checkpoints written with NumPy 1.
LEGACY_NUMPY_GLOBALS: list[Any] = [
    np._core.multiarray._reconstruct,
    (np._core.multiarray._reconstruct, "numpy.core.multiarray._reconstruct"),
    np.ndarray,
    np.dtype,
    type(np.dtype(np.uint32)),
]

CONVERT_HINT = "if you trust whoever wrote it, convert the run with `drlr convert checkpoint=<run>`"

_GLOBAL = re.compile(r"Unsupported global: GLOBAL (\S+)")


def _detail(exc: BaseException) -> str:
    """The first line of what PyTorch's restricted unpickler (or the reader) objected to."""
    text = str(exc).split("WeightsUnpickler error:", 1)[-1]
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), "")
    return f"{type(exc).__name__}: {first[:200]}"


def load_pt(path: str | os.PathLike, what: str, hint: str = CONVERT_HINT) -> Any:
    """``torch.load`` that builds tensors and plain containers only, else a one-line DrlrError.

    ``what`` names the file's role in the error (``checkpoint state``, ``replay metadata``).
    """
    path = Path(path)
    if not path.is_file():
        raise DrlrError(
            f"{path}: the {what} file is missing; pass a run dir written by `drlr train`"
        )
    try:
        with torch.serialization.safe_globals(LEGACY_NUMPY_GLOBALS):
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        match = _GLOBAL.search(str(exc))
        if match is None:
            raise DrlrError(f"{path}: cannot read the {what} ({_detail(exc)})") from exc
        raise DrlrError(
            f"{path}: refused to open the {what}: it names the Python object {match.group(1)!r}, "
            f"which drlr never unpickles (nothing of the file ran); {hint}"
        ) from exc
    except Exception as exc:  # a truncated, empty or foreign file
        raise DrlrError(f"{path}: cannot read the {what} ({_detail(exc)})") from exc


def is_safe_pt(path: str | os.PathLike) -> bool:
    """Whether ``path`` loads with the restricted unpickler and no allow-list at all."""
    try:
        torch.load(path, map_location="cpu", weights_only=True)
    except Exception:
        return False
    return True


def read_json_object(path: Path, what: str, fix: str) -> dict[str, Any]:
    """The JSON object in ``path``; one :class:`~drlr.DrlrError` line (``what`` it is, ``fix``)
    when the file cannot be read, is not JSON or holds another JSON value."""
    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DrlrError(f"{path}: cannot read {what} ({type(exc).__name__}): {fix}") from exc
    if not isinstance(value, dict):
        raise DrlrError(
            f"{path}: {what} is a JSON {type(value).__name__}, expected an object: {fix}"
        )
    return value


def check_minari_metadata(data_dir: str | os.PathLike) -> None:
    """Refuse a Minari dataset that Minari could only open by building the env it names.

    Without ``observation_space`` and ``action_space`` in ``metadata.json``, Minari calls
    ``gymnasium.make`` on the dataset's ``env_spec``, whose ``entry_point`` is any
    ``module:callable``: opening the dataset would run code it names.
    """
    path = Path(data_dir) / "metadata.json"
    fix = "restore the file from a copy of the dataset or re-record it with `drlr demos record`"
    meta = read_json_object(path, "the dataset's metadata", fix)
    missing = [k for k in ("observation_space", "action_space") if not isinstance(meta.get(k), str)]
    if missing:
        raise DrlrError(
            f"{path}: no {missing[0]}; Minari would build the env the dataset names to get it "
            "(code from the dataset), so drlr refuses it: re-record it with `drlr demos record`"
        )


# ------------------------------------------------------------------------ config naming code

_CODE_REF = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_]\w*)*:[A-Za-z_][\w.\-]*$")
_RESOLVER = re.compile(r"\$\{\s*[A-Za-z_][\w.]*\s*:")  # ${oc.env:VAR}: runs a resolver
_CODE_KEYS = ("imports", "_target_")


def code_entries(config: Any, prefix: str = "") -> list[str]:
    """``key=value`` of every config entry that names importable code.

    These are ``module:attr`` strings (env factories, experts, gymnasium's ``module:id``), every
    ``imports`` list, Hydra ``_target_`` and OmegaConf resolver interpolations such as
    ``${oc.env:VAR}`` (which would copy your environment variables into the run's config and
    logs). Values are read, never resolved or imported.
    """
    found: list[str] = []
    if isinstance(config, Mapping):
        for key, value in config.items():
            name = f"{prefix}{key}"
            if key in _CODE_KEYS and value:
                found.append(f"{name}={_show(value)}")
            else:
                found.extend(code_entries(value, name + "."))
    elif isinstance(config, list | tuple):
        for i, value in enumerate(config):
            found.extend(code_entries(value, f"{prefix[:-1]}[{i}]."))
    elif isinstance(config, str) and (_CODE_REF.match(config) or _RESOLVER.search(config)):
        found.append(f"{prefix[:-1]}={config}")
    return found


def _show(value: Any) -> str:
    if isinstance(value, list | tuple):
        return "[" + ",".join(map(str, value)) + "]"
    return str(value)


def require_code_allowed(config: Any, source: str | os.PathLike, allow: bool) -> list[str]:
    """Refuse a config from ``source`` that names code, unless the user passed ``allow_code=true``."""
    entries = code_entries(config)
    if entries and not allow:
        raise DrlrError(
            f"{source} names code that opening it would import or run: {'; '.join(entries)}; "
            "drlr takes such entries only from your own command line or config files: if you "
            "trust this run, pass allow_code=true"
        )
    return entries
