"""Atomic checkpoints of a run: ``<run_dir>/checkpoints/``.

Each checkpoint is a folder ``ckpt-<frames>`` holding ``state.pt`` (networks, optimisers, loss
state such as the entropy temperature, counters, RNG states, the logger's run id) and ``replay/``
(the filled rows of the online replay buffer, their priorities and the writer cursor). It is
written under a temporary name and renamed when complete; the file ``latest`` (replaced atomically) names the newest complete one.
A run killed at any moment, even with SIGKILL, therefore resumes from its last complete
checkpoint and loses at most the work done since then. Older checkpoints beyond ``keep`` are removed.
"""

from __future__ import annotations

import os
import random
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from drlr import DrlrError

LATEST = "latest"


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def rng_state() -> dict[str, Any]:
    """Python, NumPy and torch generator states."""
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])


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
    root.mkdir(parents=True, exist_ok=True)
    name = f"ckpt-{frames:010d}"
    tmp = root / (name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    torch.save(state, tmp / "state.pt")
    if write_extra is not None:
        write_extra(tmp)
    final = root / name
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    _write_text_atomic(root / LATEST, name)
    for old in sorted(p for p in root.glob("ckpt-*") if p.is_dir() and not p.name.endswith(".tmp"))[
        :-keep
    ]:
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    return final


def latest_checkpoint(path: str | os.PathLike) -> Path:
    """The newest complete checkpoint of a run dir (or the checkpoint folder itself)."""
    p = Path(path).expanduser()
    if (p / "state.pt").exists():
        return p
    root = p / "checkpoints"
    latest = root / LATEST
    if not latest.exists():
        raise DrlrError(
            f"{path}: no checkpoint found (expected {latest}); pass a run dir written by `drlr train`"
        )
    ckpt = root / latest.read_text().strip()
    if not (ckpt / "state.pt").exists():
        raise DrlrError(
            f"{ckpt}: the checkpoint is incomplete; remove {latest} to fall back to an older one"
        )
    return ckpt


def load_state(ckpt: Path) -> dict[str, Any]:
    try:
        return torch.load(ckpt / "state.pt", weights_only=False, map_location="cpu")
    except Exception as exc:
        raise DrlrError(
            f"{ckpt}/state.pt: cannot read the checkpoint ({type(exc).__name__}: {exc})"
        ) from exc
