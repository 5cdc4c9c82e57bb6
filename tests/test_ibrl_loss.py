"""IBRLLoss: TD3 targets by hand for IBRL and DRLR rules, the RED-Q pair, isolation, builders."""

import pytest
import torch
import yaml
from fixed_nets import HEADS, Const, batch, critic, q_by_hand, with_options
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded

from drlr.losses import BuildContext, IBRLLoss, make_algorithm
from drlr.modules.nets import NetConfig, make_deterministic_actor

GAMMA, MU = 0.9, 0.25
SPEC = Bounded(-torch.ones(1), torch.ones(1), (1,))


def reference():
    return TensorDictModule(Const(MU), in_keys=["observation"], out_keys=["action"])


def make(rule="ibrl", heads=HEADS, **kw):
    torch.manual_seed(0)
    actor = make_deterministic_actor(2, SPEC, NetConfig(hidden=(8,)))
    kw = {"policy_noise": 0.0, "noise_clip": 0.5, **kw}
    loss = IBRLLoss(
        actor,
        [critic(*h) for h in heads],
        reference(),
        rule=rule,
        action_spec=SPEC,
        **with_options(kw),
    )
    loss.make_value_estimator(gamma=GAMMA)
    return loss


def expected(loss, td, rule):
    s1 = td["next", "observation"]
    with torch.no_grad():
        a_rl = loss.actor_network.module(s1)  # target actor == actor at construction, no noise
    q_rl, q_mu = q_by_hand(s1, a_rl), q_by_hand(s1, torch.full_like(a_rl, MU))
    online = ~td["is_demo"].squeeze(-1)
    if rule == "ibrl":
        use = q_mu > q_rl
    else:  # drlr: demo rows' mean Q'(s', mu(s')) vs online rows' mean Q'(s', pi(s'))
        use = (q_mu[~online].mean() > q_rl[online].mean()).expand(6)
    not_term = (~td["next", "terminated"]).float().squeeze(-1)
    return td["next", "reward"].squeeze(-1) + GAMMA * not_term * torch.where(use, q_mu, q_rl)


@pytest.mark.parametrize("rule", ["ibrl", "drlr"])
def test_target_by_hand(rule):
    loss, td = make(rule, demos_in_loss=False), batch()
    out = loss(td)
    y = out["target_value"]  # the online rows: the demo rows are split off before the loss terms
    online = ~td["is_demo"].squeeze(-1)
    torch.testing.assert_close(y, expected(loss, td, rule)[online])
    assert y[0] == 0.0 and y[1] != 1.0  # terminated vs truncated
    assert td["td_error"].shape == (6,)
    for key in ("bootstrap_ref_selected", "bootstrap_q_ref", "bootstrap_q_rl", "target_value_mean"):
        assert out[key].ndim == 0


def test_smoothing_noise_is_clipped():
    loss, td = make("none", policy_noise=10.0, noise_clip=0.1), batch()
    s1 = td["next", "observation"]
    with torch.no_grad():
        a = loss.actor_network.module(s1)[:, 0]
    y = loss(td)["target_value"]
    # Q' is piecewise linear in a with slopes +-1: the noise moves it by at most the clip
    lo = q_by_hand(s1, (a - 0.1).unsqueeze(-1))
    hi = q_by_hand(s1, (a + 0.1).unsqueeze(-1))
    q = (y - td["next", "reward"].squeeze(-1))[2:] / GAMMA
    bound = torch.maximum(lo, hi)[2:] + 1e-5
    assert (q <= bound).all() and not torch.allclose(q, q_by_hand(s1, a.unsqueeze(-1))[2:])


def test_redq_pair_of_five():
    heads = [([1.0, 0.0], 0.0, float(b)) for b in range(5)]  # Q_k = s0 + k
    loss, td = make("none", heads=heads), batch()
    s0 = td["next", "observation"][:, 0]
    seen = set()
    for seed in range(40):
        torch.manual_seed(seed)
        k = (loss(td.clone())["target_value"] - td["next", "reward"].squeeze(-1))[2:] / GAMMA - s0[
            2:
        ]
        assert torch.allclose(k, k[0].expand_as(k), atol=1e-5)
        seen.add(round(float(k[0])))
    assert seen == {0, 1, 2, 3}


def test_gradient_isolation_and_mean_actor():
    heads = [([1.0, 0.0], float(v), 0.0) for v in (1.0, 2.0, 3.0)]
    loss, td = make("ibrl", heads=heads, actor_q_reduction="mean", demos_in_loss=False), batch()
    actor_p = [p for p in loss.actor_network_params.values(True, True) if p.requires_grad]
    critic_p = list(loss.qvalue_network_params.values(True, True))
    loss.value_loss(td)[0].backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in critic_p)
    assert all(p.grad is None for p in actor_p)
    assert all(not p.requires_grad for p in loss.reference.buffers())
    loss.zero_grad(set_to_none=True)
    loss_actor, _ = loss.actor_loss(td)
    loss_actor.backward()
    assert all(p.grad is not None for p in actor_p) and sum(p.grad.abs().sum() for p in actor_p) > 0
    assert all(p.grad is None for p in critic_p)
    with torch.no_grad():
        a = loss.actor_network.module(td["observation"])[:, 0]
    expected = -(td["observation"][:, 0] + 2.0 * a)[:4].mean()  # mean slope (1+2+3)/3
    torch.testing.assert_close(loss_actor, expected)


@pytest.mark.parametrize("name", ["ibrl", "drlr_td3", "drlr", "ibrl_sac", "rlpd"])
def test_builders_run_an_update(name):
    from importlib.resources import files

    cfg = yaml.safe_load((files("drlr.configs") / "algo" / f"{name}.yaml").read_text())
    cfg["actor_net"]["hidden"] = cfg["critic_net"]["hidden"] = [16]
    ref = make_deterministic_actor(2, SPEC, NetConfig(hidden=(8,))).requires_grad_(False)
    algo = make_algorithm(cfg, 2, SPEC, BuildContext(demo_states=torch.randn(20, 2), reference=ref))
    assert algo.reads_demo_rows and algo.loss.num_qvalue_nets == cfg["num_qvalue_nets"]
    if cfg["critic_net"].get("layer_norm"):
        assert any(isinstance(m, nn.LayerNorm) for m in algo.loss.qvalue_network.modules())
    td = batch()
    out = algo.loss(td)
    params = [p for g in algo.optimizers.values() for p in g.params if p.requires_grad]
    before = [p.detach().clone() for p in params]
    sum(out[k] for g in algo.optimizers.values() for k in g.loss_keys).backward()
    for group in algo.optimizers.values():
        group.optimizer.step()
    assert all(not torch.equal(p.detach(), b) for p, b in zip(params, before, strict=True))
    acting = algo.exploration_policy(TensorDict({"observation": torch.randn(3, 2)}, [3]))
    assert acting["action"].shape == (3, 1)
    assert ("ref_selected" in acting.keys()) == (cfg["rule"] != "none")


def test_actor_dropout_trains_but_does_not_act():
    from importlib.resources import files

    from torchrl.envs.utils import ExplorationType, set_exploration_type

    cfg = yaml.safe_load((files("drlr.configs") / "algo" / "ibrl.yaml").read_text())
    cfg["actor_net"] = {"hidden": [32], "dropout": 0.5}
    cfg["num_qvalue_nets"] = 2  # twins: no random pair, so acting is deterministic
    cfg["critic_net"]["hidden"] = [16]
    ref = make_deterministic_actor(2, SPEC, NetConfig(hidden=(8,))).requires_grad_(False)
    algo = make_algorithm(cfg, 2, SPEC, BuildContext(demo_states=torch.randn(20, 2), reference=ref))
    obs = TensorDict({"observation": torch.randn(16, 2)}, [16])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        acts = [algo.eval_policy(obs.clone())["action"] for _ in range(2)]
        explore = [algo.exploration_policy(obs.clone())["action"] for _ in range(2)]
    assert torch.equal(*acts) and torch.equal(*explore)  # no dropout while acting
    assert algo.loss.actor_network.training  # ... but the loss's actor keeps it
    td = batch()
    assert not torch.equal(algo.loss.actor_loss(td)[0], algo.loss.actor_loss(td)[0])


def test_docstring_example_runs():
    import doctest

    import drlr.losses.ibrl as module

    assert doctest.testmod(module, raise_on_error=True).attempted > 5


FOUR_HEADS = [
    ([1.0, 0.0], 1.0, 0.0),
    ([0.0, 1.0], -1.0, 0.5),
    ([0.5, 0.5], 2.0, -1.0),
    ([-1.0, 0.5], 0.0, 1.0),
]


def test_ibrl_selects_with_one_pair_and_evaluates_with_a_fresh_pair():
    """IBRL (q_agent.py): argmax over {pi, mu} under one random pair, value under another."""
    loss = make("ibrl", heads=FOUR_HEADS)
    td = batch()[:4]
    s1 = td["next", "observation"]
    with torch.no_grad():
        a_rl = loss.actor_network.module(s1)
    a_mu = torch.full_like(a_rl, MU)
    q_rl = torch.stack([q_by_hand(s1, a_rl, [h]) for h in FOUR_HEADS])  # [4 heads, 4 rows]
    q_mu = torch.stack([q_by_hand(s1, a_mu, [h]) for h in FOUR_HEADS])
    not_term = (~td["next", "terminated"]).float().squeeze(-1)
    reward = td["next", "reward"].squeeze(-1)
    differs = 0
    for seed in range(20):
        torch.manual_seed(seed)
        torch.randn_like(td["action"])  # the smoothing noise the loss draws first
        select, fresh = torch.randperm(4)[:2], torch.randperm(4)[:2]
        use_mu = q_mu[select].min(0)[0] > q_rl[select].min(0)[0]
        chosen = torch.where(use_mu, q_mu, q_rl)
        expected = reward + GAMMA * not_term * chosen[fresh].min(0)[0]
        same_pair = reward + GAMMA * not_term * chosen[select].min(0)[0]
        torch.manual_seed(seed)
        _, meta = loss.value_loss(td.clone())
        torch.testing.assert_close(meta["target_value"], expected)
        differs += int(not torch.allclose(expected, same_pair))
    assert differs >= 5  # the fresh pair changes the target: the test tells the two rules apart


@pytest.mark.parametrize("reduction", ["first", "min", "mean"])
def test_q_normalize_scales_every_actor_q_reduction(reduction):
    """TD3+BC's lambda = alpha / mean|Q| multiplies the actor's RL term whichever critic reduction
    the actor reads, TD3's first critic included (scaled by that critic's own mean |Q|)."""
    heads = [([1.0, 0.0], float(v), 0.0) for v in (1.0, 2.0, 3.0)]
    plain, td = make("ibrl", heads=heads, actor_q_reduction=reduction), batch()
    scaled = make("ibrl", heads=heads, actor_q_reduction=reduction, q_normalize=2.5)
    base, meta = plain.actor_loss(td.clone())
    out, _ = scaled.actor_loss(td.clone())
    q = meta["state_action_value_actor"]
    q_red = {"first": q[0], "min": q.min(0)[0], "mean": q.mean(0)}[reduction]
    torch.testing.assert_close(out, base * 2.5 / q_red.abs().mean())
    assert not torch.allclose(out, base)
