"""The k nearest demo states of ``drlr_nearest`` (the paper's future work), searched exactly by one
matrix product, with the reference policy's actions at the demo states computed once.

The rule compares Q'(s, pi(s)) with the mean of Q'(s'_k, mu(s'_k)) over each state's k nearest
demo states, at every acting step and in every update's bootstrap target, so the search over all
N demo states is its main cost. :class:`NearestDemos` keeps, per demo set:

- the demo states centred on their mean and whitened (Mahalanobis; plain for Euclidean), and their
  squared norms. The order of ``|x - d|^2 = |x|^2 - 2 x.d + |d|^2`` over d is that of
  ``|d|^2 - 2 x.d`` (``|x|^2`` is the same for every d): one ``addmm`` and a ``topk``, where
  ``torch.cdist`` whitened both sides and took square roots at every call. Centring keeps the
  norms small, so the subtraction loses little precision;
- mu(d) at every demo state: mu is frozen during RL, so the actions of the k nearest states are
  gathered instead of recomputed on ``B x k`` states.

Both are rebuilt when the demo states, the whitener or mu's weights change in place (a
``load_state_dict``, a resume); pickling (to a collector worker) drops them, and the process that
uses them rebuilds them.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn


def whiten(states: torch.Tensor, whitener: torch.Tensor | None) -> torch.Tensor:
    """``states @ W`` with W W^T = the demo precision, so Euclidean = Mahalanobis distance."""
    return states if whitener is None else states @ whitener


def nearest_indices(
    queries: torch.Tensor, points: torch.Tensor, sq_norms: torch.Tensor, k: int
) -> torch.Tensor:
    """Indices ``[B, k]`` of the ``k`` ``points`` ``[N, d]`` nearest to each of ``queries``
    ``[B, d]`` (nearest first), given ``sq_norms = |points|^2`` ``[N]``."""
    score = torch.addmm(sq_norms, queries, points.T, alpha=-2.0)  # |d|^2 - 2 x.d  [B, N]
    return score.topk(min(k, points.shape[0]), dim=-1, largest=False).indices


def nearest_demo_states(
    states: torch.Tensor, demo_states: torch.Tensor, k: int, whitener: torch.Tensor | None = None
) -> torch.Tensor:
    """The ``k`` demo states nearest to each state: ``[B, obs] -> [B, k, obs]`` (``[obs] -> [k,
    obs]``), nearest first.

    Euclidean without ``whitener``; Mahalanobis under the demo Gaussian with it (see
    :class:`drlr.diagnostics.DemoGaussian`). Stateless; :class:`NearestDemos` caches the demo side.
    """
    idx = _search(states, *_index(demo_states, whitener), k)
    return demo_states[idx]


def _index(demo_states: torch.Tensor, whitener: torch.Tensor | None):
    """``(centre, whitener, points, sq_norms)``: the demo side of the search."""
    centre = demo_states.mean(0)
    points = whiten(demo_states - centre, whitener)
    return centre, whitener, points, (points * points).sum(-1)


def _search(states, centre, whitener, points, sq_norms, k) -> torch.Tensor:
    flat = states.reshape(-1, states.shape[-1])
    idx = nearest_indices(whiten(flat - centre, whitener), points, sq_norms, k)
    return idx.reshape(*states.shape[:-1], idx.shape[-1])


def _version_key(*tensors: torch.Tensor | None) -> tuple:
    return tuple(
        None if t is None else (t.data_ptr(), t._version, t.device, tuple(t.shape)) for t in tensors
    )


class NearestDemos:
    """The demo side of ``drlr_nearest`` for one owner (an action selector or a loss): see the
    module docstring. ``self(states, demo_states, k, whitener, reference, mu)`` returns the k
    nearest demo states ``[*B, k, obs]`` and mu's actions there ``[*B, k, action]``."""

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._index: tuple | None = None  # (centre, whitener, points, sq_norms)
        self._actions: torch.Tensor | None = None

    def __getstate__(self) -> dict:
        return {}  # derived data: rebuilt where it is used

    def __setstate__(self, state: dict) -> None:
        self.__init__()

    def __call__(
        self,
        states: torch.Tensor,
        demo_states: torch.Tensor,
        k: int,
        whitener: torch.Tensor | None,
        reference: nn.Module,
        mu: Callable[[torch.Tensor], torch.Tensor],
    ) -> tuple[torch.Tensor, torch.Tensor]:
        key = _version_key(demo_states, whitener, *reference.parameters(), *reference.buffers())
        if key != self._key:
            self._build(demo_states, whitener, mu)
            self._key = key
        idx = _search(states, *self._index, k)
        return demo_states[idx], self._actions[idx]

    @torch.no_grad()
    def _build(self, demo_states, whitener, mu) -> None:
        self._index = _index(demo_states, whitener)
        self._actions = mu(demo_states)
