"""The loss contract (losses/contract.py): drlr's losses meet it, and a loss of a user's own that
lacks what the run uses ends in one line when the run builds it."""

from __future__ import annotations

import pytest
import torch
from torchrl.data import Bounded
from torchrl.objectives import SACLoss

from drlr import DrlrError
from drlr.config import compose, plain
from drlr.losses import BuildContext, SelectionLoss, check_loss, make_algorithm
from drlr.losses.algorithms import FAMILIES
from drlr.modules.nets import make_critic, make_deterministic_actor, make_sac_actor

SPEC = Bounded(-torch.ones(2), torch.ones(2), (2,))


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_every_shipped_method_meets_the_whole_contract(name):
    algo_cfg = {**plain(compose([f"algo={name}"]).algo), "pretrain_steps": 0}
    ctx = BuildContext(
        task_defaults={}, demo_states=torch.randn(8, 3), reference=make_deterministic_actor(3, SPEC)
    )
    loss = make_algorithm(algo_cfg, 3, SPEC, ctx).loss
    assert isinstance(loss, SelectionLoss)
    check_loss(loss, {**algo_cfg, "pretrain_steps": 10})


def test_a_loss_without_what_the_run_uses_is_one_line():
    plain_sac = SACLoss(make_sac_actor(3, SPEC), make_critic(3, 2), action_spec=SPEC)
    check_loss(plain_sac, {"name": "mine"})  # nothing beyond a LossModule is used: accepted
    with pytest.raises(DrlrError, match=r"lacks deterministic_action \(DeterministicActor"):
        check_loss(plain_sac, {"name": "mine", "pretrain_steps": 100})
    with pytest.raises(DrlrError, match=r"lacks selection, reference \(HoldsReference"):
        check_loss(plain_sac, {"name": "mine", "uses_reference": True})
    with pytest.raises(DrlrError, match="not a TorchRL LossModule"):
        check_loss(torch.nn.Linear(2, 2), {"name": "mine"})
