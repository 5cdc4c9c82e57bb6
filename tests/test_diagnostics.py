"""Diagnostics: BC loss, Monte-Carlo returns, Q-return bias, demo Gaussian, glossary coverage."""

import pytest
import torch
from fixed_nets import CatLinear, Const
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded
from torchrl.modules import ValueOperator

import drlr.diagnostics as diag
from drlr import DrlrError
from drlr.diagnostics import (
    DemoGaussian,
    bc_loss,
    discounted_returns,
    q_return_bias,
    training_diagnostics,
)
from drlr.losses import Algorithm, DRLRLoss
from drlr.modules.nets import make_sac_actor

SPEC = Bounded(-torch.ones(1), torch.ones(1), (1,))


def critic(w):
    lin = CatLinear(3, 1)
    with torch.no_grad():
        lin.weight.copy_(torch.tensor([w]))
        lin.bias.zero_()
    return ValueOperator(lin, in_keys=["observation", "action"])


def test_bc_loss_on_online_rows_only():
    actor = TensorDictModule(Const(0.5), in_keys=["observation"], out_keys=["action"])
    batch = TensorDict(
        {
            "observation": torch.zeros(4, 2),
            "action": torch.tensor([[0.5], [1.5], [-0.5], [9.0]]),
            "is_demo": torch.tensor([[False], [False], [False], [True]]),
        },
        [4],
    )
    assert float(bc_loss(actor, batch)) == pytest.approx((0 + 1 + 1) / 3)
    assert float(bc_loss(actor, batch.exclude("is_demo"))) == pytest.approx(
        (0 + 1 + 1 + 8.5**2) / 4
    )


def test_discounted_returns_restart_after_done():
    r = torch.tensor([1.0, 2.0, 3.0, 4.0])
    done = torch.tensor([False, True, False, False])
    g = discounted_returns(r, done, 0.5)
    assert g.tolist() == [1 + 0.5 * 2, 2.0, 3 + 0.5 * 4, 4.0]
    g2 = discounted_returns(torch.stack([r, r]), torch.stack([done, ~done]), 0.5)
    assert g2[0].tolist() == g.tolist() and g2[1].tolist() == [1.0, 2 + 0.5 * 3, 3.0, 4.0]


def rollout(shape):
    t = shape[-1]
    obs = torch.arange(t, dtype=torch.float32).expand(*shape).unsqueeze(-1).repeat_interleave(2, -1)
    return TensorDict(
        {
            "observation": obs,
            "action": torch.ones(*shape, 1),
            "next": {
                "reward": torch.ones(*shape, 1),
                "done": torch.zeros(*shape, 1, dtype=torch.bool),
            },
        },
        list(shape),
    )


def test_q_return_bias_by_hand():
    # twin critics Q1 = s0 + a, Q2 = s0 + 2a: min = s0 + 1 at a = 1; Q_t = t + 1
    loss = DRLRLoss(
        make_sac_actor(2, SPEC), [critic([1.0, 0.0, 1.0]), critic([1.0, 0.0, 2.0])], rule="none"
    )
    ro = rollout((3,))
    ro["next", "done"][-1] = True
    g = torch.tensor([1 + 0.5 + 0.25, 1 + 0.5, 1.0])
    expected = (torch.tensor([1.0, 2.0, 3.0]) - g).mean()
    assert float(q_return_bias(loss, ro, gamma=0.5)) == pytest.approx(float(expected))
    batched = rollout((2, 3))
    batched["next", "done"][:, -1] = True
    assert float(q_return_bias(loss, batched, gamma=0.5)) == pytest.approx(float(expected))
    loss.make_value_estimator(gamma=0.5)
    assert float(q_return_bias(loss, ro)) == pytest.approx(float(expected))


def test_demo_gaussian_mahalanobis_and_ridge():
    g = torch.Generator().manual_seed(0)
    demo = torch.randn(20000, 2, generator=g) * torch.tensor([2.0, 0.5]) + torch.tensor([1.0, -1.0])
    gauss = DemoGaussian(demo, ridge=0.0)
    d = gauss.mahalanobis(torch.tensor([[3.0, -1.0], [1.0, -0.5], [1.0, -1.0]]))
    torch.testing.assert_close(d, torch.tensor([1.0, 1.0, 0.0]), atol=0.03, rtol=0.03)
    singular = torch.cat(
        [torch.randn(50, 1, generator=g), torch.zeros(50, 1)], -1
    )  # constant coordinate
    d = DemoGaussian(singular).mahalanobis(torch.tensor([[0.0, 0.0], [0.0, 0.1]]))
    assert torch.isfinite(d).all() and d[1] > 10 * d[0]
    with pytest.raises(DrlrError, match="N>=2"):
        DemoGaussian(torch.zeros(1, 2))


def test_training_diagnostics_keys_and_values():
    loss = DRLRLoss(make_sac_actor(2, SPEC), [critic([1.0, 0.0, 1.0])] * 2, rule="none")
    algo = Algorithm("sac", loss, loss.actor_network, loss.actor_network, {}, 0.005)
    demo = torch.randn(100, 2)
    batch = TensorDict(
        {
            "observation": torch.randn(6, 2),
            "action": torch.rand(6, 1),
            "is_demo": torch.zeros(6, 1, dtype=torch.bool),
        },
        [6],
    )
    gauss = DemoGaussian(demo)
    out = training_diagnostics(algo, batch, gauss)
    assert set(out) == {"bc_loss_rl", "demo_mahalanobis"}
    assert float(out["demo_mahalanobis"]) == pytest.approx(
        float(gauss.mahalanobis(batch["observation"]).mean())
    )
    assert set(training_diagnostics(algo, batch, None)) == {"bc_loss_rl"}


def test_every_logged_metric_is_in_the_glossary():
    names = {line.split("``")[1] for line in diag.__doc__.splitlines() if line.startswith("- ``")}
    loss = DRLRLoss(make_sac_actor(2, SPEC), critic([1.0, 0.0, 1.0]), rule="none")
    out = loss(
        TensorDict(
            {
                "observation": torch.randn(3, 2),
                "action": torch.rand(3, 1),
                "next": {
                    "observation": torch.randn(3, 2),
                    "reward": torch.randn(3, 1),
                    "done": torch.zeros(3, 1, dtype=torch.bool),
                    "terminated": torch.zeros(3, 1, dtype=torch.bool),
                },
            },
            [3],
        )
    )
    logged = set(out.keys()) | {"ref_selected", "q_ref", "q_rl", "bootstrap_q_ref", "q_return_bias"}
    logged |= {"bc_loss_rl", "demo_mahalanobis"}
    assert logged <= names, logged - names


def test_glossary_is_in_the_method_doc():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "method.md").read_text()
    names = [line.split("``")[1] for line in diag.__doc__.splitlines() if line.startswith("- ``")]
    assert all(f"| `{name}` |" in doc for name in names)
