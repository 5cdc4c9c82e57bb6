"""A reference ensemble run stacked gives the member-by-member mean, follows weight changes,
and leaves gradients, dropout and export to the member-by-member path."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torchrl.data import Bounded

from drlr.modules.stacked_members import StackedMembers
from drlr.reference.policy import EnsembleMean, build_reference

OBS, ACT = 23, 9


def ensemble(k: int = 5, **net) -> EnsembleMean:
    spec = Bounded(-torch.ones(ACT), torch.ones(ACT), (ACT,))
    torch.manual_seed(0)
    ref = build_reference({"ensemble": k, "net": {"hidden": [32, 32], **net}}, OBS, spec)
    for m in ref.module.members:  # members with their own input statistics
        m[0].fit(torch.randn(50, OBS) * 3 + torch.randn(OBS))
    return ref.module


def one_by_one(net: EnsembleMean, x: torch.Tensor) -> torch.Tensor:
    return torch.stack([m(x) for m in net.members], 0).mean(0)


@pytest.mark.parametrize("shape", [(OBS,), (1, OBS), (7, OBS), (128, OBS), (3, 4, OBS)])
def test_stacked_equals_member_by_member(shape):
    net = ensemble()
    x = torch.randn(*shape)
    with torch.no_grad():
        assert net._stacked_members().usable()
        got, want = net(x), one_by_one(net, x)
    assert got.shape == want.shape == (*shape[:-1], ACT)
    torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-6)


def test_stacked_copy_follows_in_place_changes_and_loaded_weights():
    net, other = ensemble(), ensemble()
    with torch.no_grad():
        for m in other.members:
            m[1][0][0].weight.mul_(-2.0)
    x = torch.randn(16, OBS)
    with torch.no_grad():
        before = net(x)
        net.members[2][1][0][0].bias.add_(1.0)  # in place (an optimiser step)
        moved = net(x)
        assert not torch.allclose(moved, before)
        torch.testing.assert_close(moved, one_by_one(net, x), rtol=1e-6, atol=1e-6)
        net.load_state_dict(other.state_dict())  # a checkpoint loaded into the members
        torch.testing.assert_close(net(x), other(x), rtol=1e-6, atol=1e-6)
        net.members[0][1][0][2].weight = nn.Parameter(torch.zeros(32, 32))  # replaced
        torch.testing.assert_close(net(x), one_by_one(net, x), rtol=1e-6, atol=1e-6)


def test_gradients_go_member_by_member():
    net = ensemble()
    x = torch.randn(8, OBS)
    assert not net._stacked_members().usable()  # grad mode, trainable members
    net(x).pow(2).sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in net.members[1].parameters())
    net.requires_grad_(False)  # a frozen reference runs stacked even in grad mode
    assert net._stacked_members().usable()


def test_dropout_members_are_not_stacked():
    stacked = StackedMembers([nn.Sequential(nn.Linear(3, 4), nn.Dropout(0.1)) for _ in range(3)])
    assert not stacked.supported and not stacked.usable()
    net = ensemble(dropout=0.1)
    with torch.no_grad():
        assert not net._stacked_members().usable()
        net.eval()
        x = torch.randn(5, OBS)
        torch.testing.assert_close(net(x), one_by_one(net, x))


def test_traced_export_keeps_the_member_graph():
    net = ensemble().requires_grad_(False)
    x = torch.randn(2, OBS)
    traced = torch.jit.trace(net, x, check_trace=False)  # as drlr.export.writer traces
    net.members[1][1][0][0].bias.add_(1.0)
    # a trace of the stacked path would have frozen the stacked copy as constants
    assert "baddbmm" not in str(traced.graph)
    torch.testing.assert_close(traced(x), one_by_one(net, x), rtol=1e-6, atol=1e-6)
