"""DRLRLoss: critic targets computed by hand for every rule, gradient isolation, demo rows, ensemble."""

import pytest
import torch
from fixed_nets import HEADS, Const, batch, critic, q_by_hand, with_options
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives.sac import compute_rsample_log_prob

from drlr import DrlrError
from drlr.losses import DRLRLoss
from drlr.modules.nets import NetConfig, make_sac_actor
from drlr.selection import Selection

GAMMA, ALPHA, MU = 0.9, 0.5, 0.25
SPEC = Bounded(-torch.ones(1), torch.ones(1), (1,))


def make(rule="drlr", heads=HEADS, **kw):
    torch.manual_seed(0)
    actor = make_sac_actor(2, SPEC, NetConfig(hidden=(8,)))
    reference = TensorDictModule(Const(MU), in_keys=["observation"], out_keys=["action"])
    kw = {"alpha_init": ALPHA, "fixed_alpha": True, **kw}
    loss = DRLRLoss(actor, [critic(*h) for h in heads], reference, rule=rule, **with_options(kw))
    loss.make_value_estimator(gamma=GAMMA)
    return loss


def rl_sample(loss, td, seed):
    """The RL sample and its log-prob at s_{t+1}, drawn as the loss draws it (same seed)."""
    torch.manual_seed(seed)
    with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
        return compute_rsample_log_prob(loss.actor_network.get_dist(td["next"].copy()))


def expected_target(loss, td, use_ref, seed=1):
    a, logp = rl_sample(loss, td, seed)
    s1 = td["next", "observation"]
    q_rl, q_mu = q_by_hand(s1, a), q_by_hand(s1, torch.full_like(a, MU))
    v = torch.where(use_ref(q_rl, q_mu, s1), q_mu, q_rl) - ALPHA * logp
    not_term = (~td["next", "terminated"]).float().squeeze(-1)
    return td["next", "reward"].squeeze(-1) + GAMMA * not_term * v


def target(loss, td, seed=1):
    torch.manual_seed(seed)
    return loss._compute_target_v2(td)


ONLINE = torch.tensor([True] * 4 + [False] * 2)


def drlr_hand(q_rl, q_mu, s1):
    return (q_mu[~ONLINE].mean() > q_rl[ONLINE].mean()).expand(6)


def per_sample_hand(q_rl, q_mu, s1):
    return q_mu[~ONLINE].mean() > q_rl


DEMO_STATES = torch.tensor([[0.0, 0.0], [2.0, 1.0], [-2.0, 2.0]])


def nearest_hand(q_rl, q_mu, s1):
    near = torch.stack([DEMO_STATES[((DEMO_STATES - s) ** 2).sum(-1).argmin()] for s in s1])
    return q_by_hand(near, torch.full((6, 1), MU)) > q_rl


@pytest.mark.parametrize(
    ("rule", "hand", "kw"),
    [
        ("drlr", drlr_hand, {}),
        ("drlr_per_sample", per_sample_hand, {}),
        ("drlr_nearest", nearest_hand, {"demo_states": DEMO_STATES, "selection": Selection(k=1)}),
        ("ibrl", lambda q_rl, q_mu, s1: q_mu > q_rl, {}),
        ("ibrl_soft", lambda q_rl, q_mu, s1: q_mu > q_rl, {"selection": Selection(beta=1e6)}),
        ("none", lambda q_rl, q_mu, s1: torch.zeros(6, dtype=torch.bool), {}),
    ],
)
def test_target_by_hand(rule, hand, kw):
    loss, td = make(rule, **kw), batch()
    y = target(loss, td)
    torch.testing.assert_close(y, expected_target(loss, td, hand))
    assert y[0] == td["next", "reward"][0, 0]  # terminated: no bootstrap
    assert y[1] != td["next", "reward"][1, 0]  # truncated: bootstrapped through


def test_drlr_decision_flips_with_the_demo_states():
    loss, td = make("drlr"), batch()
    out = loss(td.clone())
    td_low = td.clone()
    td_low["next", "observation"][4:] = -10.0  # demo next-states with a low reference value
    torch.manual_seed(1)
    y_low = loss._compute_target_v2(td_low)
    torch.testing.assert_close(y_low, expected_target(loss, td_low, drlr_hand))
    low = float(loss._last_bootstrap["bootstrap_ref_selected"])
    td_high = td.clone()
    td_high["next", "observation"][4:] = 10.0
    torch.manual_seed(1)
    loss._compute_target_v2(td_high)
    high = float(loss._last_bootstrap["bootstrap_ref_selected"])
    assert (low, high) == (0.0, 1.0)
    assert {
        "bootstrap_ref_selected",
        "bootstrap_q_ref",
        "bootstrap_q_rl",
        "target_value_mean",
    } <= set(out.keys())


def test_entropy_term_uses_the_rl_sample_even_when_mu_wins():
    loss, td = make("ibrl"), batch()
    td["next", "observation"][:] = torch.tensor([0.0, 5.0])  # q_mu = min(0.25, 4.75) > q_rl < 1
    y = target(loss, td, seed=3)
    _, logp = rl_sample(loss, td, 3)
    assert float(loss._last_bootstrap["bootstrap_ref_selected"]) == 1.0
    expected = td["next", "reward"].squeeze(-1) + GAMMA * (MU - ALPHA * logp)
    torch.testing.assert_close(y[1:], expected[1:])


def test_diagnostics_match_the_online_rows():
    loss, td = make("ibrl"), batch()
    torch.manual_seed(1)
    out = loss(td)
    a, _ = rl_sample(loss, td, 1)
    s1 = td["next", "observation"]
    q_rl, q_mu = q_by_hand(s1, a), q_by_hand(s1, torch.full_like(a, MU))
    torch.testing.assert_close(out["bootstrap_q_rl"], q_rl[:4].mean())
    torch.testing.assert_close(out["bootstrap_q_ref"], q_mu[:4].mean())
    torch.testing.assert_close(out["bootstrap_ref_selected"], (q_mu > q_rl)[:4].float().mean())
    assert td["td_error"].shape == (6,) and out["loss_qvalue"].ndim == 0


def grads(params):
    return [p.grad for p in params]


def test_gradient_isolation():
    loss = make("drlr", fixed_alpha=False)
    actor_p = [p for p in loss.actor_network_params.values(True, True) if p.requires_grad]
    critic_p = list(loss.qvalue_network_params.values(True, True))
    others = list(loss.target_qvalue_network_params.values(True, True)) + list(
        loss.reference.parameters()
    )
    others += list(loss.reference.buffers())
    loss(batch())["loss_qvalue"].backward()
    assert all(g is not None and g.abs().sum() > 0 for g in grads(critic_p))
    assert all(g is None for g in grads(actor_p)) and loss.log_alpha.grad is None
    assert all(not p.requires_grad and p.grad is None for p in others)
    loss.zero_grad(set_to_none=True)
    loss(batch())["loss_actor"].backward()
    assert all(g is not None and g.abs().sum() > 0 for g in grads(actor_p))
    assert all(g is None for g in grads(critic_p)) and loss.log_alpha.grad is None
    loss.zero_grad(set_to_none=True)
    loss(batch())["loss_alpha"].backward()
    assert loss.log_alpha.grad is not None and all(g is None for g in grads(actor_p + critic_p))


@pytest.mark.parametrize("demos_in_loss", [False, True])
def test_demo_rows_train_only_with_demos_in_loss(demos_in_loss):
    loss = make("drlr", demos_in_loss=demos_in_loss)
    td = batch()
    changed = td.clone()
    changed["next", "reward"][4:] += 100.0
    changed["action"][4:] = -changed["action"][4:]
    changed["observation"][4:] += 3.0
    outs = []
    for b in (td, changed):
        torch.manual_seed(5)
        outs.append(loss(b))
    same = [torch.equal(outs[0][k], outs[1][k]) for k in ("loss_qvalue", "loss_actor")]
    assert same == [not demos_in_loss] * 2


def test_random_pair_ensemble_and_mean_actor():
    heads = [([1.0, 0.0], 0.0, float(b)) for b in (0.0, 1.0, 2.0, 3.0, 4.0)]  # Q_k = s0 + k
    loss = make("none", heads=heads, actor_q_reduction="mean")
    td = batch()
    s0 = td["next", "observation"][:, 0]
    seen = set()
    for seed in range(40):
        y = target(loss, td, seed)
        _, logp = rl_sample(loss, td, seed)
        k = (y - td["next", "reward"].squeeze(-1)) / GAMMA + ALPHA * logp - s0  # min of the pair
        k = k[2:]  # rows that bootstrap fully (row 0 terminal, row 1 checked below)
        assert torch.allclose(k, k[0].expand_as(k), atol=1e-4)  # one pair for the whole batch
        seen.add(round(float(k[0])))
    assert seen == {0, 1, 2, 3}  # min over a random pair: never 4, not always 0
    # actor on the mean of all 5 heads: alpha * logp - (s0 + 2)
    torch.manual_seed(9)
    loss_actor, _ = loss.actor_loss(td)
    torch.manual_seed(9)
    with set_exploration_type(ExplorationType.RANDOM):
        _, lp = compute_rsample_log_prob(loss.actor_network.get_dist(td))
    expected = (ALPHA * lp - (td["observation"][:, 0] + 2.0))[:4].mean()
    torch.testing.assert_close(loss_actor, expected)


def test_bad_configuration_is_one_clear_error():
    with pytest.raises(DrlrError, match="needs a reference policy"):
        DRLRLoss(make_sac_actor(2, SPEC), critic(*HEADS[0]), None, rule="drlr")
    with pytest.raises(DrlrError, match="demo_states"):
        make("drlr_nearest")
    loss = make("drlr")
    with pytest.raises(DrlrError, match="needs demo rows"):
        loss(batch().exclude("is_demo"))


def test_docstring_example_runs():
    import doctest

    import drlr.losses.drlr as module

    assert doctest.testmod(module, raise_on_error=True).attempted > 5


def test_prefilled_demo_transitions_in_replay_train_like_online_rows():
    loss = make("drlr")
    td = batch()
    td["index"] = torch.tensor([0, 1, 2, 3, -1, -1])
    td["is_demo"][0] = True  # a demo transition copied into replay: it has a replay index
    changed = td.clone()
    changed["next", "reward"][0] += 100.0
    outs = []
    for b in (td, changed):
        torch.manual_seed(5)
        outs.append(loss(b))
    assert not torch.equal(outs[0]["loss_qvalue"], outs[1]["loss_qvalue"])
    changed = td.clone()
    changed["next", "reward"][4:] += 100.0  # rows of the demo storage (index -1) still do not train
    torch.manual_seed(5)
    assert torch.equal(loss(changed)["loss_qvalue"], outs[0]["loss_qvalue"])


def test_row_split_is_a_slice_for_online_rows_first_else_the_mask():
    from drlr.losses.demo_rows import _row_split

    first = torch.tensor([True, True, True, False, False])
    assert _row_split(first) == (slice(0, 3), slice(3, None))
    mixed = torch.tensor([True, False, True, False, True])
    keep, demo = _row_split(mixed)
    assert torch.equal(keep, mixed) and torch.equal(demo, ~mixed)
    x = torch.arange(5)
    for mask in (first, mixed):  # the same rows either way
        keep, demo = _row_split(mask)
        assert torch.equal(x[keep], x[mask]) and torch.equal(x[demo], x[~mask])
