"""The demo rows of a mixed batch in a selection loss: which rows train which term.

A mixed batch (:class:`drlr.data.sampler.MixedSampler`) holds online rows and demo rows
(``is_demo`` True and ``index`` < 0; demo transitions prefilled into replay count as online).
:class:`DemoRowsMixin` gives a selection loss the paper's handling of them: the demo rows serve
the ``drlr`` comparison (their next states are the demo states s') and are split off before the
loss terms, unless the loss's :class:`~drlr.config.loss_options.LossOptions` say
``demos_in_loss`` (every term, RLPD) or ``demos_in_critic`` (the critic term only).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from tensordict import TensorDictBase

from drlr.data.reference_actions import NEXT_REF_ACTION
from drlr.selection import online_weight


def _row_split(mask: torch.Tensor) -> tuple[slice | torch.Tensor, slice | torch.Tensor]:
    """Indices of the True and the False rows of ``mask``: two slices when the True rows are a
    prefix (a TensorDict slice is a view, a boolean index a copy), else the mask and its negation."""
    k = int(mask.sum())
    if bool(mask[:k].all()):
        return slice(0, k), slice(k, None)
    return mask, ~mask


class DemoRowsMixin:
    """Row weights and the split of a mixed batch (see the module docstring).

    Needs from the loss: ``options`` (resolved: ``demos_in_loss`` is a bool), ``tensor_keys``
    with ``is_demo``, ``index`` and ``observation``, and ``_add_diagnostics`` /
    ``_add_actor_terms`` / ``_last_target`` for :meth:`_forward_mixed`.
    """

    _critic_term = False  # True while the critic loss reads the row weights
    _demo_next_obs: torch.Tensor | None = None  # set by _forward_mixed for one call
    _demo_next_mu: torch.Tensor | None = None  # their stored mu(s'), when the batch has it

    def _online_weight(self, tensordict: TensorDictBase) -> torch.Tensor | None:
        """1 on online rows, 0 on demo rows (``[B]``; see :func:`drlr.selection.online_weight`).

        Remembered for the last tensordict asked about (the loss terms of one forward ask up to
        six times about the same rows); :meth:`_forward_mixed` forgets it when it returns.
        """
        memo = self.__dict__.get("_online_memo")
        if memo is not None and memo[0] is tensordict:
            return memo[1]
        weight = online_weight(tensordict, self.tensor_keys.is_demo, self.tensor_keys.index)
        self.__dict__["_online_memo"] = (tensordict, weight)
        return weight

    def _maybe_get_priority_weight(self, tensordict: TensorDictBase) -> torch.Tensor | None:
        """Priority weights times the online mask: demo rows do not train unless ``demos_in_loss``
        (every term) or ``demos_in_critic`` (the critic term only)."""
        weights = super()._maybe_get_priority_weight(tensordict)
        opts = self.options
        demos_train = opts.demos_in_loss or (opts.demos_in_critic and self._critic_term)
        online = None if demos_train else self._online_weight(tensordict)
        if online is None:
            return weights
        return online if weights is None else weights * online

    @contextmanager
    def _critic_rows(self) -> Iterator[None]:
        """While the critic loss runs: with ``demos_in_critic`` its row weights keep the demo rows."""
        self._critic_term = True
        try:
            yield
        finally:
            self._critic_term = False

    def _forward_mixed(self, tensordict: TensorDictBase, base_forward) -> TensorDictBase:
        """Run the base loss on the rows that train; demo rows only serve the comparison.

        Unless ``demos_in_loss`` or ``demos_in_critic``, the demo rows of a mixed batch are split
        off before the loss terms (their weight there is 0, so the losses are those of the online
        rows alone); their next states are kept for the ``drlr`` comparison. With
        ``demos_in_critic`` every row reaches the loss and the row weights (online mask) keep the
        actor and temperature terms on the online rows. The ``td_error`` priority is written
        back for every row of ``tensordict`` (0 on split-off demo rows). The split is a slice
        when the online rows come first (drlr's mixed batches), else one boolean index (a host
        sync on a GPU, free on a CPU). The actor's terms beyond the paper
        (:mod:`drlr.losses.actor_terms`) are added on every row of ``tensordict``.
        """
        self._demo_next_obs = self._demo_next_mu = None
        online = self._online_weight(tensordict)
        mask = None if online is None else online.bool()
        if mask is not None and not bool(mask.all()):
            mask, demo_rows = _row_split(mask)
            obs_key = ("next", self.tensor_keys.observation)
            self._demo_next_obs = tensordict.get(obs_key)[demo_rows]
            stored = tensordict.get(NEXT_REF_ACTION, None)
            self._demo_next_mu = None if stored is None else stored[demo_rows]
        split = not (self.options.demos_in_loss or self.options.demos_in_critic)
        if mask is not None and self._demo_next_obs is not None and split:
            rows = tensordict[mask]
        else:
            rows, mask = tensordict, None
        try:
            out = base_forward(rows)
        finally:
            self._demo_next_obs = self._demo_next_mu = None
            self.__dict__["_online_memo"] = None
        if mask is not None:
            priority = rows.get(self.tensor_keys.priority)
            full = priority.new_zeros(tensordict.shape)
            full[mask] = priority
            tensordict.set(self.tensor_keys.priority, full)
        self._add_diagnostics(out, self._last_target, rows)
        self._add_actor_terms(out, tensordict)
        return out
