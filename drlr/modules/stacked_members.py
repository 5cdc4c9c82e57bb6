"""The mean of an ensemble of same-shaped networks, all members in one batched pass.

A reference policy mu can be an ensemble (``ref.ensemble``, the drawer's default is 5 BC members;
mu(s) = mean_k mu_k(s), :class:`drlr.reference.policy.EnsembleMean`). Run member by member on a CPU, one
state costs the Python and kernel-launch overhead of every member, which the selector pays at
every env step. :class:`StackedMembers` stacks the members' weights once (``[N, ...]`` per tensor)
and evaluates them with ``torch.baddbmm``, as :mod:`drlr.modules.critic_ensemble` does for critics: for
the drawer's ensemble about half the time for one state, and a few per cent for 128 states, where
the matrix work dominates. The values equal the member-by-member ones up to float rounding
(``tests/test_stacked_members.py``).

The stacked copy is rebuilt when any member's tensor changes (its in-place version counter or its
storage), so training a member, or loading a checkpoint into one, is seen at the next call. It is
used only where no gradient is asked for (the reference is frozen during RL) and not while the
network is traced or compiled (export keeps the member-by-member graph).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from drlr.modules.critic_ensemble import plan_layers, run_stacked_layers


class StackedMembers:
    """``mean_k f_k(x)`` for members ``f_k`` of one layer structure (see the module docstring).

    Args:
        members: the member networks (the first one's structure is planned; every member must
            have the same parameter and buffer names and shapes, or stacking is refused).
        extra_kinds: module classes with buffers but no parameters, as for
            :func:`drlr.modules.critic_ensemble.plan_layers` (e.g. an input standardisation).
    """

    def __init__(self, members: Sequence[nn.Module], extra_kinds: dict | None = None) -> None:
        self.members = list(members)
        self.layers = plan_layers(self.members[0], (), extra_kinds) if self.members else None
        self._names = self._tensor_names() if self.layers else None
        # each member's (layer module, tensor name) of every tensor the planned layers read
        self._leaves = [
            [(_leaf(m, prefix), name) for prefix, name in self._names or ()] for m in self.members
        ]
        if self._names and not _same_shapes(self._leaves):
            self._names = None
        self._key: list | None = None
        self._params: dict[tuple[str, ...], torch.Tensor] = {}

    @property
    def supported(self) -> bool:
        """Whether the members' structure can be run stacked."""
        return self._names is not None

    def _tensor_names(self) -> list[tuple[tuple[str, ...], str]]:
        """``(layer path, tensor name)`` of every tensor the planned layers read."""
        names = []
        for kind, prefix, _ in self.layers:
            if kind in ("linear", "layer_norm"):
                names += [(prefix, "weight"), (prefix, "bias")]
            elif kind != "act":
                names += [(prefix, name) for name in kind[1]]
        return names

    def usable(self) -> bool:
        """Whether this call may use the stacked copy: no gradient wanted, not traced or compiled."""
        if not self.supported or torch.jit.is_tracing() or torch.compiler.is_compiling():
            return False
        if torch.onnx.is_in_onnx_export():
            return False
        if torch.is_grad_enabled():
            return not any(p.requires_grad for m in self.members for p in m.parameters())
        return True

    def _stacked(self) -> dict[tuple[str, ...], torch.Tensor]:
        """The stacked tensors ``[N, ...]`` by key, rebuilt when a member's tensor was replaced,
        moved or changed in place (its identity, storage or version counter)."""
        tensors = [[_tensor(leaf, name) for leaf, name in member] for member in self._leaves]
        key = [(id(t), t.data_ptr(), t._version) for member in tensors for t in member]
        if key != self._key:
            self._params = {
                (*prefix, name): torch.stack([member[i].detach() for member in tensors])
                for i, (prefix, name) in enumerate(self._names)
            }
            self._key = key
        return self._params

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        params = self._stacked()
        batch = x.shape[:-1]
        flat = x.reshape(-1, x.shape[-1])
        out = run_stacked_layers(self.layers, params, flat.expand(len(self.members), *flat.shape))
        return out.mean(0).reshape(*batch, out.shape[-1])


def _leaf(member: nn.Module, prefix: tuple[str, ...]) -> nn.Module:
    module = member
    for part in prefix:
        module = module._modules[part]
    return module


def _tensor(module: nn.Module, name: str) -> torch.Tensor:
    tensor = module._parameters.get(name)
    return module._buffers[name] if tensor is None else tensor


def _same_shapes(leaves: list[list[tuple[nn.Module, str]]]) -> bool:
    shapes = [[_tensor(leaf, name).shape for leaf, name in member] for member in leaves]
    return all(s == shapes[0] for s in shapes)
