"""Atomic checkpoints of a run: ``<run_dir>/checkpoints/``.

Each checkpoint is a folder ``ckpt-<frames>`` holding ``state.pt`` (networks, optimisers, loss
state such as the entropy temperature, counters, RNG states, the training env's and collector's
state for an exact resume (:mod:`drlr.run.exact_resume`), the logger's run id) and ``replay/``
(the filled rows of the online replay buffer, their priorities and the writer cursor). It is
written under a temporary name and renamed when complete; the file ``latest`` (replaced atomically) names the newest complete one.
A run killed at any moment, even with SIGKILL, therefore resumes from its last complete
checkpoint and loses at most the work done since then. Older checkpoints beyond ``keep`` are removed.

Every file of a checkpoint holds tensors and plain Python values only (the NumPy RNG state is
stored as a tensor), so :func:`load_state` opens it with PyTorch's restricted unpickler
(:func:`drlr.files.safe_io.load_pt`): a crafted file is refused before any of it runs.
:func:`convert_run` rewrites the checkpoints of a run you trust that were written in another form.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import re
import shutil
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

from drlr import DrlrError
from drlr.data import verify_replay
from drlr.files.safe_io import is_safe_pt, load_pt
from drlr.files.write_errors import SPACE_HINT, is_disk_full, write_failure_reason

LATEST = "latest"
MANIFEST = "manifest.json"
_CKPT_NAME = re.compile(r"^ckpt-\d+$")


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def rng_state() -> dict[str, Any]:
    """Python, NumPy and torch generator states, as tensors and plain Python values (and the CUDA
    generators' once a run has used them)."""
    name, keys, pos, has_gauss, cached = np.random.get_state()
    state = {
        "python": random.getstate(),
        "numpy": (name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, cached),
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore :func:`rng_state` (also the NumPy-array form that older checkpoints hold)."""
    random.setstate(state["python"])
    name, keys, pos, has_gauss, cached = state["numpy"]
    keys = keys.numpy() if isinstance(keys, torch.Tensor) else np.asarray(keys)
    np.random.set_state((name, keys.astype(np.uint32), int(pos), int(has_gauss), float(cached)))
    torch.set_rng_state(state["torch"])
    cuda = state.get("cuda")  # restored where the same GPUs are; a CPU resume draws on the CPU only
    if cuda is not None and torch.cuda.is_available() and len(cuda) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(list(cuda))


@contextmanager
def rng_untouched() -> Iterator[None]:
    """Run a side task (diagnostics, an evaluation) without moving the training generators: the
    run learns the same numbers whatever its log and evaluation intervals."""
    state = rng_state()
    try:
        yield
    finally:
        set_rng_state(state)


def checkpoint_name(frames: int) -> str:
    """The folder name of the checkpoint at ``frames``: ``ckpt-<frames, 10 digits>``."""
    return f"ckpt-{frames:010d}"


def save_checkpoint(
    run_dir: str | os.PathLike,
    frames: int,
    state: dict[str, Any],
    write_extra: Callable[[Path], None] | None = None,
    keep: int = 2,
) -> Path:
    """Write ``ckpt-<frames>`` atomically, point ``latest`` at it, prune old ones.

    ``write_extra(folder)`` writes further parts (the replay buffer) into the checkpoint folder.
    """
    root = Path(run_dir) / "checkpoints"
    name = checkpoint_name(frames)
    tmp = root / (name + ".tmp")
    try:
        root.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        torch.save(state, tmp / "state.pt")
        if write_extra is not None:
            write_extra(tmp)
        write_manifest(tmp)
        final = root / name
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)
        _write_text_atomic(root / LATEST, name)
    except (OSError, RuntimeError) as exc:
        if not isinstance(exc, OSError) and not is_disk_full(exc):
            raise
        shutil.rmtree(tmp, ignore_errors=True)
        (root / (LATEST + ".tmp")).unlink(missing_ok=True)
        raise DrlrError(_not_written(run_dir, name, exc, tmp / "state.pt")) from exc
    for old in sorted(p for p in root.glob("ckpt-*") if p.is_dir() and not p.name.endswith(".tmp"))[
        :-keep
    ]:
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    return final


def _not_written(run_dir: str | os.PathLike, name: str, exc: BaseException, path: Path) -> str:
    """The line for a checkpoint whose write failed: why, what is intact, what to do."""
    return (
        f"checkpoint {name} not written ({write_failure_reason(exc, path)}); {intact_hint(run_dir)}"
    )


def intact_hint(run_dir: str | os.PathLike) -> str:
    """What a run that stopped on a failed write keeps, and how to go on: the last complete
    checkpoint (named by ``latest``) and the resume command, or that none was complete yet."""
    root = Path(run_dir) / "checkpoints"
    latest = root / LATEST
    last = latest.read_text().strip() if latest.is_file() else None
    if last:
        return (
            f"the last complete checkpoint, {root / last}, is intact: {SPACE_HINT}, then "
            f"continue with drlr train resume={run_dir}"
        )
    return f"no checkpoint was complete yet: {SPACE_HINT} and start the run again"


def write_manifest(folder: Path) -> None:
    """``manifest.json``: every file of the checkpoint with its size and SHA-256."""
    files = {
        str(f.relative_to(folder)): {"size": f.stat().st_size, "sha256": _sha256(f)}
        for f in sorted(folder.rglob("*"))
        if f.is_file() and f.name != MANIFEST
    }
    (folder / MANIFEST).write_text(json.dumps({"files": files}, indent=1))


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def checkpoint_problem(ckpt: Path) -> str | None:
    """Why ``ckpt`` cannot be used (None: complete). Checked against its manifest when it has one
    (checkpoints written before manifests existed only need ``state.pt``)."""
    if not (ckpt / "state.pt").is_file():
        return "no state.pt"
    manifest = ckpt / MANIFEST
    if not manifest.is_file():
        return None
    try:
        files = json.loads(manifest.read_text())["files"]
    except (ValueError, KeyError, TypeError):
        return f"{MANIFEST} is unreadable"
    for name, entry in files.items():
        f = ckpt / name
        if not f.is_file():
            return f"{name} is missing"
        if f.stat().st_size != entry.get("size") or _sha256(f) != entry.get("sha256"):
            return f"{name} differs from the manifest (size or SHA-256)"
    return None


def _older_checkpoints(root: Path, newer_than: str | None = None) -> list[Path]:
    found = sorted(
        (p for p in root.glob("ckpt-*") if p.is_dir() and _CKPT_NAME.match(p.name)), reverse=True
    )
    return [p for p in found if newer_than is None or p.name != newer_than]


def _no_checkpoints_hint(run_dir: Path) -> str:
    """What to do about a run dir without checkpoints: a run trained with ``checkpoint.interval=0``
    wrote none (its metrics are all there is); anything else is not a run dir."""
    from drlr.files.yaml_files import read_yaml

    try:
        config = read_yaml(run_dir / "config.yaml", dict, "a run's config", "")
        interval = config["checkpoint"]["interval"]
    except (DrlrError, KeyError, TypeError):
        interval = None
    if interval == 0:
        return (
            "this run was trained with checkpoint.interval=0, which writes none; train with "
            "checkpoint.interval > 0 to evaluate or resume it later"
        )
    return "pass a run dir written by `drlr train`"


def latest_checkpoint(path: str | os.PathLike) -> Path:
    """The newest complete checkpoint of a run dir (or the checkpoint folder itself, verified).

    ``latest`` names the newest; when it is missing, dangling, incomplete or damaged (a file
    differs from the manifest), the newest older checkpoint that verifies is used instead, and one
    line on stderr says so.
    """
    p = Path(path).expanduser()
    if (p / "state.pt").exists():
        problem = checkpoint_problem(p)
        if problem:
            raise DrlrError(
                f"{p}: the checkpoint is damaged ({problem}); pass its run dir to use an older one"
            )
        return p
    root = p / "checkpoints"
    latest = root / LATEST
    if not root.is_dir():
        raise DrlrError(f"{path}: no checkpoint found (no {root}); {_no_checkpoints_hint(p)}")
    name = latest.read_text().strip() if latest.is_file() else None
    if name is not None and _CKPT_NAME.match(name):
        problem = checkpoint_problem(root / name)
        if problem is None:
            return root / name
        reason = f"{root / name} is unusable ({problem})"
    elif name is None:
        reason = f"{latest} is missing"
    else:
        reason = f"{latest} names {name[:80]!r}, not a checkpoint folder"
    for older in _older_checkpoints(root, name):
        if checkpoint_problem(older) is None:
            print(f"drlr: {reason}; using the newest complete checkpoint, {older}", file=sys.stderr)
            return older
    raise DrlrError(
        f"{reason}, and no older complete checkpoint is left in {root}: start a new run"
    )


def load_state(ckpt: Path) -> dict[str, Any]:
    """The checkpoint's state, after checking that every file of the checkpoint opens safely.

    The replay files are checked here too (not loaded), so that a run with a bad one is refused
    before anything of the run is built or written.
    """
    path = Path(ckpt) / "state.pt"
    state = load_pt(path, "checkpoint state")
    if not isinstance(state, dict) or not isinstance(state.get("config"), dict):
        raise DrlrError(f"{path}: not a drlr checkpoint state (no saved config)")
    if (Path(ckpt) / "replay").is_dir():
        verify_replay(Path(ckpt) / "replay")
    return state


# ------------------------------------------------------------------------------------ convert


def _plain(value: Any) -> Any:
    """``value`` with NumPy arrays and scalars replaced by tensors and Python numbers."""
    if isinstance(value, np.ndarray) and value.dtype != object:
        return torch.from_numpy(np.array(value))
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_plain(v) for v in value)
    return value


def _convert_file(path: Path) -> bool:
    """Rewrite one ``.pt`` of a trusted run in the safe form; False when it already is."""
    if is_safe_pt(path):
        return False
    # The user vouched for this run (`drlr convert`): the only place drlr unpickles freely.
    value = _plain(torch.load(path, map_location="cpu", weights_only=False))
    tmp = path.with_name(path.name + ".convert.tmp")
    torch.save(value, tmp)
    if not is_safe_pt(tmp):
        tmp.unlink()
        load_pt(path, path.name, hint="drlr cannot convert it: it holds objects drlr never writes")
    os.replace(tmp, path)
    return True


def convert_run(path: str | os.PathLike) -> list[Path]:
    """Rewrite the checkpoints of a run you trust so that they open safely; the files changed.

    Loads each ``state.pt`` and ``replay/replay_meta.pt`` with the full unpickler (this executes
    what the file says: only for runs you trust), turns NumPy values into tensors and numbers and
    replaces the file atomically once the result opens with the restricted unpickler.
    """
    p = Path(path).expanduser()
    if (p / "state.pt").exists():
        folders = [p]
    else:
        folders = sorted(
            f for f in (p / "checkpoints").glob("ckpt-*") if f.is_dir() and _CKPT_NAME.match(f.name)
        )
    if not folders:
        raise DrlrError(f"{path}: no checkpoint found; pass a run dir written by `drlr train`")
    files = [f / name for f in folders for name in ("state.pt", "replay/replay_meta.pt")]
    return [f for f in files if f.exists() and _convert_file(f)]
