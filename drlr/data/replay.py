"""The online replay (:func:`make_online_replay`): TorchRL's prioritized buffer (the priority is the loss's
``td_error``), or its uniform buffer when ``alpha=0``, in RAM or memory-mapped; saved and loaded with a checkpoint."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import (
    LazyMemmapStorage,
    LazyTensorStorage,
    PrioritizedSampler,
    TensorDictPrioritizedReplayBuffer,
    TensorDictReplayBuffer,
)

from drlr import DrlrError
from drlr.files.safe_io import load_pt

# ---------------------------------------------------------------------------------------- buffers


REPLAY_STORAGES = ("memory", "memmap")


def make_online_replay(
    capacity: int,
    alpha: float,
    beta: float,
    scratch_dir: str | os.PathLike | None,
    storage: str = "memmap",
) -> TensorDictReplayBuffer:
    """The online replay: TorchRL's prioritized buffer, or a uniform one when ``alpha=0``.

    ``alpha=0`` makes prioritized sampling uniform, so the sum trees would only cost time (about
    0.8 ms per gradient step at batch 128 on a CPU for sampling and the priority write); a plain
    ``TensorDictReplayBuffer`` with uniform sampling is used instead. ``storage``: ``memory``
    (a tensor storage in RAM, the fastest to sample) or ``memmap`` (memory-mapped files in
    ``scratch_dir``, for buffers larger than RAM).
    """
    if storage not in REPLAY_STORAGES:
        raise DrlrError(
            f"unknown replay.storage {storage!r}: choose one of {list(REPLAY_STORAGES)}"
        )
    if storage == "memmap":
        store = LazyMemmapStorage(int(capacity), scratch_dir=scratch_dir, existsok=True)
    else:
        store = LazyTensorStorage(int(capacity))
    if not alpha:
        return TensorDictReplayBuffer(storage=store)
    return TensorDictPrioritizedReplayBuffer(
        alpha=alpha, beta=beta, priority_key="td_error", storage=store
    )


def is_prioritized(replay: TensorDictReplayBuffer) -> bool:
    """Whether the buffer samples by priority (and keeps sum trees)."""
    return isinstance(replay.sampler, PrioritizedSampler)


_REPLAY_META_KEYS = ("len", "writer", "max_priority", "sum", "min")


def save_replay(replay: TensorDictPrioritizedReplayBuffer, path: str | os.PathLike) -> None:
    """Checkpoint the filled part of a prioritized replay: rows, priorities, writer cursor.

    TorchRL's ``dumps`` copies the whole capacity (73 MB for an almost empty 300k drawer buffer)
    and reads the priority trees element by element; this writes only the ``len(replay)`` rows.
    The metadata holds tensors, numbers and dicts only, so it opens with ``weights_only=True``.
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    n = len(replay)
    idx = np.arange(n)
    sampler = replay.sampler
    trees = is_prioritized(replay) and n
    meta = {
        "len": n,
        "writer": replay._writer.state_dict(),
        "max_priority": sampler._max_priority if is_prioritized(replay) else 1.0,
        "sum": torch.as_tensor(sampler._sum_tree[idx]) if trees else torch.zeros(0),
        "min": torch.as_tensor(sampler._min_tree[idx]) if trees else torch.zeros(0),
    }
    torch.save(meta, path / "replay_meta.pt")
    if n:
        replay.storage.get(torch.arange(n)).memmap(prefix=path / "rows")


def _read_replay_meta(path: Path) -> dict[str, Any]:
    meta = load_pt(path / "replay_meta.pt", "replay metadata")
    missing = [k for k in _REPLAY_META_KEYS if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise DrlrError(f"{path / 'replay_meta.pt'}: not drlr replay metadata (no {missing[0]!r})")
    return meta


def _read_replay_rows(path: Path, device: str | None = None) -> TensorDict:
    """The saved rows; pickled non-tensor fields are refused (they could run code)."""
    try:
        return TensorDict.load_memmap(path / "rows", allow_pickle=False, device=device)
    except Exception as exc:
        raise DrlrError(
            f"{path / 'rows'}: cannot open the replay rows ({type(exc).__name__}: "
            f"{(str(exc).splitlines() or [''])[0][:200]})"
        ) from exc


def verify_replay(path: str | os.PathLike) -> None:
    """Check that :func:`load_replay` would open ``path`` safely, without reading the rows."""
    path = Path(path)
    if _read_replay_meta(path)["len"]:
        _read_replay_rows(path, device="meta")


def load_replay(replay: TensorDictPrioritizedReplayBuffer, path: str | os.PathLike) -> None:
    """Restore :func:`save_replay`'s checkpoint into an empty buffer of the same capacity.

    Opens only tensors and plain values (``weights_only`` metadata, memory-mapped rows without
    pickle): a crafted file is refused with a one-line :class:`~drlr.DrlrError`.
    """
    path = Path(path)
    meta = _read_replay_meta(path)
    n = meta["len"]
    if n:
        replay.extend(_read_replay_rows(path).clone())
    if is_prioritized(replay):
        if n and meta["sum"].numel() == n:  # else saved uniform: the priorities stay uniform
            idx = np.arange(n)
            replay.sampler._sum_tree[idx] = meta["sum"].numpy()
            replay.sampler._min_tree[idx] = meta["min"].numpy()
        replay.sampler._max_priority = meta["max_priority"]
    replay._writer.load_state_dict(meta["writer"])
