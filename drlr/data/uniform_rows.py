"""Uniform replay sampling that reads the sampled rows straight from the storage's tensors.

``TensorDictReplayBuffer.sample`` on a uniform buffer (``RandomSampler`` over a tensor storage) is
four things: TorchRL's index draw (``storage._rand_given_ndim``), the rows at those indices, an
``index`` entry, and around them locks, a ``tree_map``, a slice of the storage to its filled length,
TensorDict indexing and metadata writes. On a CPU, for a batch of 128 transitions, the rest costs
about three times the rows themselves (0.13 against 0.04 ms, hot; more inside a training loop),
and a mixed online + demo batch adds a TensorDict ``cat`` (0.37 ms in all).
:func:`uniform_rows` keeps TorchRL's draw (the same generator, the same numbers, in the same order)
and indexes each leaf tensor of the storage; :func:`mixed_uniform_rows` draws from two buffers and
concatenates leaf by leaf. The result equals TorchRL's ``sample`` (``tests/test_uniform_rows.py``).

Only buffers whose sampling is exactly that are read this way (:func:`reads_uniform_rows`):
TorchRL's own ``sample``, a ``RandomSampler``, a one-dimensional tensor storage (in memory or
memory-mapped), no transforms, no sample unit, no writer generations, no prefetch, no pinned
memory. Anything else (prioritized replay, for one) goes through TorchRL's ``sample``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import RandomSampler, TensorDictReplayBuffer, TensorStorage


def reads_uniform_rows(buffer: TensorDictReplayBuffer) -> bool:
    """Whether ``buffer.sample`` is a uniform draw of rows of a 1-D tensor storage and nothing else."""
    if not isinstance(buffer, TensorDictReplayBuffer):
        return False
    cls = type(buffer)
    storage = getattr(buffer, "_storage", None)
    transform = getattr(buffer, "_transform", None)
    return (
        cls.sample is TensorDictReplayBuffer.sample
        and cls._sample is TensorDictReplayBuffer._sample
        and type(getattr(buffer, "_sampler", None)) is RandomSampler
        and isinstance(storage, TensorStorage)
        and getattr(buffer, "_sample_unit", None) is None
        and not getattr(buffer._writer, "tracks_generations", False)
        and not getattr(buffer, "_pin_memory", False)
        and not getattr(buffer, "_prefetch", False)
        and (transform is None or not len(transform))
        and storage.ndim == 1
    )


def _draw(buffer: TensorDictReplayBuffer, n: int) -> tuple[TensorDictBase, torch.Tensor]:
    storage = buffer._storage
    if len(storage) == 0:
        raise RuntimeError("cannot sample from an empty replay buffer")
    return storage._storage, storage._rand_given_ndim(n)


def _rows(td: TensorDictBase, index: torch.Tensor) -> TensorDict:
    out = {}
    for key, value in td.items():
        out[key] = _rows(value, index) if isinstance(value, TensorDictBase) else value[index]
    return TensorDict._new_unsafe(out, index.shape, device=td.device)


def _cat_rows(
    first: TensorDictBase, i: torch.Tensor, second: TensorDictBase, j: torch.Tensor
) -> TensorDict:
    """Rows ``i`` of ``first`` then rows ``j`` of ``second``, with ``first``'s keys in its order."""
    out = {}
    for key, value in first.items():
        other = second.get(key)
        if isinstance(value, TensorDictBase):
            out[key] = _cat_rows(value, i, other, j)
        else:
            out[key] = torch.cat([value[i], other[j]], 0)
    return TensorDict._new_unsafe(out, (i.shape[0] + j.shape[0],), device=first.device)


def uniform_rows(buffer: TensorDictReplayBuffer, n: int) -> TensorDict:
    """``buffer.sample(n)`` for a buffer of :func:`reads_uniform_rows`: the rows and ``index``."""
    rows, index = _draw(buffer, n)
    out = _rows(rows, index)
    out.set("index", index)
    return out


def mixed_uniform_rows(
    online: TensorDictReplayBuffer, n: int, demos: TensorDictReplayBuffer, m: int
) -> TensorDict:
    """``n`` rows of ``online`` then ``m`` of ``demos`` (drawn in that order), the online rows'
    keys, ``index`` -1 on the demo rows: what :class:`drlr.data.MixedSampler` builds from two
    TorchRL samples and a ``cat``."""
    rows, i = _draw(online, n)
    demo_rows, j = _draw(demos, m)
    out = _cat_rows(rows, i, demo_rows, j)
    out.set("index", torch.cat([i, torch.full((m,), -1, dtype=i.dtype, device=i.device)]))
    return out
