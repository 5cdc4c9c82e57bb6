"""drlr's tensor paths in the SAC loss compute TorchRL's numbers (drlr/modules/tanh_gaussian.py, losses/drlr.py)."""

from __future__ import annotations

import copy

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss, ValueEstimators
from torchrl.objectives.sac import compute_rsample_log_prob

from drlr.losses import DRLRLoss
from drlr.modules.nets import make_critic, make_deterministic_actor, make_sac_actor
from drlr.modules.tanh_gaussian import TanhGaussianHead
from drlr.selection import ActionSelector, Selection


def _grads(module: nn.Module) -> torch.Tensor:
    return torch.cat([p.grad.reshape(-1) for p in module.parameters() if p.grad is not None])


@pytest.mark.parametrize("low,high,dim", [(-1.0, 1.0, 3), (-2.0, 2.0, 1), (-2.0, 3.0, 4)])
def test_head_is_bitwise_torchrl_tanh_normal(low, high, dim):
    spec = Bounded(low * torch.ones(dim), high * torch.ones(dim), (dim,))
    actor = make_sac_actor(5, spec)
    head = TanhGaussianHead.of(actor)
    obs = 3 * torch.randn(64, 5)
    out = []
    for sample in (
        lambda: compute_rsample_log_prob(actor.get_dist(TensorDict({"observation": obs}, [64]))),
        lambda: head(obs),
    ):
        torch.manual_seed(0)
        action, log_prob = sample()
        (action.pow(2).sum() + log_prob.pow(2).sum()).backward()
        out.append((action.detach(), log_prob.detach(), _grads(actor)))
        actor.zero_grad()
    for torchrl_value, head_value in zip(*out, strict=True):
        assert torch.equal(torchrl_value, head_value)
    assert out[0][2].abs().sum() > 0


@pytest.mark.parametrize("low,high,dim", [(-1.0, 1.0, 3), (-2.0, 3.0, 4)])
def test_acting_sample_is_torchrls_random_action(low, high, dim):
    """The selector acts with head.sample under random exploration: TorchRL's action, bitwise."""
    spec = Bounded(low * torch.ones(dim), high * torch.ones(dim), (dim,))
    actor = make_sac_actor(5, spec)
    obs = 3 * torch.randn(16, 5)
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        torch.manual_seed(1)
        want = actor(TensorDict({"observation": obs}, [16]))["action"]
        torch.manual_seed(1)
        got = TanhGaussianHead.of(actor).sample(obs)
    assert torch.equal(got, want)


def test_selector_acts_as_through_the_policy_module():
    spec = Bounded(-torch.ones(2), torch.ones(2), (2,))
    actor, reference = make_sac_actor(5, spec), make_deterministic_actor(5, spec)
    loss = DRLRLoss(actor, make_critic(5, 2), reference, demo_states=torch.randn(30, 5))
    selector = ActionSelector(
        actor,
        reference,
        loss.qvalue_network,
        loss.target_qvalue_network_params,
        torch.randn(30, 5),
        selection=Selection(compare_batch_size=8),
        mode="rl",
    )
    td = TensorDict({"observation": torch.randn(4, 5)}, [4])
    out = []
    for lean in (True, False):
        selector.__dict__["_pi_head_cache"] = None if lean else (actor, None)
        with set_exploration_type(ExplorationType.RANDOM):
            torch.manual_seed(2)
            out.append(selector(td.clone())["action"])
    assert selector.__dict__["_pi_head_cache"][1] is None
    assert torch.equal(out[0], out[1])


def test_other_actors_keep_torchrl_path():
    spec = Bounded(-torch.ones(2), torch.ones(2), (2,))
    actor = make_sac_actor(3, spec)
    actor.module[1].distribution_kwargs["tanh_loc"] = True
    assert TanhGaussianHead.of(actor) is None
    assert TanhGaussianHead.of(make_critic(3, 2)) is None


def _batch(n: int, obs_dim: int, spec: Bounded) -> TensorDict:
    return TensorDict(
        {
            "observation": torch.randn(n, obs_dim),
            "action": spec.rand((n,)),
            "next": {
                "observation": torch.randn(n, obs_dim),
                "reward": torch.randn(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.arange(n).reshape(n, 1) % 7 == 0,
            },
        },
        [n],
    )


def test_rule_free_loss_equals_torchrl_sac_loss():
    """Same nets, same seed: DRLRLoss without a rule gives SACLoss's losses and gradients."""
    spec = Bounded(-2 * torch.ones(2), 2 * torch.ones(2), (2,))
    actor, critic = make_sac_actor(4, spec), make_critic(4, 2)
    kwargs = {"num_qvalue_nets": 2, "loss_function": "l2", "alpha_init": 0.3, "action_spec": spec}
    ours = DRLRLoss(actor, critic, None, rule="none", **kwargs)
    theirs = SACLoss(copy.deepcopy(actor), copy.deepcopy(critic), **kwargs)
    theirs.qvalue_network_params.data.copy_(ours.qvalue_network_params.data)
    theirs.target_qvalue_network_params.data.copy_(ours.target_qvalue_network_params.data)
    losses, grads = [], []
    for loss in (ours, theirs):
        loss.make_value_estimator(ValueEstimators.TD0, gamma=0.9)
        torch.manual_seed(1)
        batch = _batch(32, 4, spec)
        out = loss(batch)
        (out["loss_qvalue"] + out["loss_actor"] + out["loss_alpha"]).backward()
        losses.append(out.select("loss_qvalue", "loss_actor", "loss_alpha", "entropy"))
        grads.append(_grads(loss))
    for key in losses[0].keys():
        torch.testing.assert_close(losses[0][key], losses[1][key], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-4, atol=1e-6)
