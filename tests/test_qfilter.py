"""Beyond the paper: Q-filtered BC, demo rows in the critic, the eval gap; all off = the paper.

Numbers by hand with the fixed networks of ``fixed_nets``: twin critics Q_1 = s0 + a,
Q_2 = s1 - a + 0.5 (target = their min), the reference mu(s) = 0.25, and a SAC actor whose
deterministic action is pi(s) = tanh(0.5 s0).
"""

import random

import numpy as np
import pytest
import torch
from fixed_nets import HEADS, batch, const_policy, critic, q_by_hand, with_options
from small_algos import OBS, random_transitions, small_algo_cfg
from small_algos import SPEC as SPEC_2D
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives.sac import compute_rsample_log_prob

from drlr import DrlrError
from drlr.data import DemoStorage, MixedSampler, as_transitions, make_online_replay
from drlr.losses import BuildContext, DRLRLoss, IBRLLoss, LossOptions, make_algorithm
from drlr.modules.nets import NetConfig, make_deterministic_actor, make_sac_actor
from drlr.run.evaluation import evaluation_gaps
from drlr.run.updates import AlgorithmStepper

GAMMA, ALPHA, MU, W = 0.9, 0.5, 0.25, 2.0
SPEC = Bounded(-torch.ones(1), torch.ones(1), (1,))


def linear_actor():
    """SAC actor with loc = 0.5 s0: its deterministic action is tanh(0.5 s0)."""
    actor = make_sac_actor(2, SPEC, NetConfig(hidden=()))
    (lin,) = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        lin.weight.copy_(torch.tensor([[0.5, 0.0], [0.0, 0.0]]))
        lin.bias.zero_()
    return actor


def make(rule="drlr", heads=HEADS, reference=None, **kw):
    kw = {"alpha_init": ALPHA, "fixed_alpha": True, **kw}
    reference = const_policy(MU) if reference is None else reference
    loss = DRLRLoss(
        linear_actor(), [critic(*h) for h in heads], reference, rule=rule, **with_options(kw)
    )
    loss.make_value_estimator(gamma=GAMMA)
    return loss


def mixed_batch():
    """``fixed_nets.batch`` (4 online + 2 demo rows) with row 2 moved where pi beats mu."""
    td = batch()
    td["observation"][2] = torch.tensor([0.0, -0.5])  # Q'(s, pi=0) = 0 > Q'(s, mu) = -0.25
    return td


def bc_by_hand(td, mu=MU):
    """W / B * sum_i 1[Q'(s, a*) > Q'(s, pi)] ||pi - a*||^2 and the kept rows."""
    s, a = td["observation"], td["action"]
    pi = torch.tanh(0.5 * s[:, :1])
    a_star = torch.where(td["is_demo"], a, torch.full_like(a, mu))
    keep = q_by_hand(s, a_star) > q_by_hand(s, pi)
    return W * (keep * (pi - a_star).pow(2).sum(-1)).mean(), keep


def test_actor_is_the_hand_written_policy():
    td = mixed_batch()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        pi = linear_actor()(td.select("observation"))["action"]
    torch.testing.assert_close(pi, torch.tanh(0.5 * td["observation"][:, :1]))


def test_qfilter_term_equals_the_hand_computed_value():
    td = mixed_batch()
    expected, keep = bc_by_hand(td)
    assert keep.tolist() == [True, True, False, True, True, False]  # rows 2 and 5: pi wins
    out = make(bc_weight=W)(td)
    torch.testing.assert_close(out["loss_bc"], expected)
    assert float(out["bc_filtered"]) == pytest.approx(4 / 6)


def test_qfilter_term_is_zero_where_pi_wins():
    td = mixed_batch()
    base = make(bc_weight=W)(td.clone())["loss_bc"]
    moved = td.clone()
    moved["action"][5] = 0.9  # a new demo action on row 5, where pi still wins
    assert not bc_by_hand(moved)[1][5]
    torch.testing.assert_close(make(bc_weight=W)(moved)["loss_bc"], base)
    # every row: pi beats mu (both heads increase with a, mu and the demo actions at -1)
    heads = [([1.0, 0.0], 1.0, 0.0), ([0.0, 1.0], 1.0, 0.5)]
    low = td.clone()
    low["action"][:] = -1.0
    out = make(heads=heads, reference=const_policy(-1.0), bc_weight=W)(low)
    assert float(out["loss_bc"]) == 0.0 and float(out["bc_filtered"]) == 0.0


def test_qfilter_sends_gradient_to_the_actor_only():
    reference = make_deterministic_actor(2, SPEC, NetConfig(hidden=(4,)))
    loss = make(reference=reference, bc_weight=W)
    critic_p = list(loss.qvalue_network_params.values(True, True))
    target_p = list(loss.target_qvalue_network_params.values(True, True))
    actor_p = [p for p in loss.actor_network_params.values(True, True) if p.requires_grad]
    loss(mixed_batch())["loss_bc"].backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in actor_p)
    assert all(p.grad is None for p in critic_p + target_p)
    assert all(p.grad is None for p in reference.parameters())
    assert loss.log_alpha.grad is None


def test_qfilter_on_the_td3_loss():
    heads = [HEADS[0], HEADS[1], HEADS[0]]
    actor = make_deterministic_actor(2, SPEC, NetConfig(hidden=(4,)))
    loss = IBRLLoss(actor, [critic(*h) for h in heads], const_policy(MU), action_spec=SPEC)
    loss_bc = IBRLLoss(
        actor,
        [critic(*h) for h in heads],
        const_policy(MU),
        action_spec=SPEC,
        options=LossOptions(bc_weight=W),
    )
    for lo in (loss, loss_bc):
        lo.make_value_estimator(gamma=GAMMA)
    torch.manual_seed(0)
    out = loss_bc(mixed_batch())
    assert {"loss_bc", "bc_filtered"} <= set(out.keys())
    assert "loss_bc" not in loss(mixed_batch()).keys()
    out["loss_bc"].backward()
    assert all(p.grad is None for p in loss_bc.qvalue_network_params.values(True, True))
    with torch.no_grad():
        pi = actor(mixed_batch().select("observation"))["action"]
    td = mixed_batch()
    a_star = torch.where(td["is_demo"], td["action"], torch.full_like(td["action"], MU))
    s = td["observation"]
    # 3 heads, num_min 2: the filter uses one random pair; the value lies between the pair cases
    keeps = [
        q_by_hand(s, a_star, p) > q_by_hand(s, pi, p)
        for p in ([heads[0], heads[1]], [heads[0], heads[2]], [heads[1], heads[2]])
    ]
    values = [W * (k * (pi - a_star).pow(2).sum(-1)).mean() for k in keeps]
    assert any(torch.isclose(out["loss_bc"], v) for v in values)


def test_anneal_by_selection_scales_by_the_bootstrap_fraction():
    for far, fraction in ((10.0, 1.0), (-10.0, 0.0)):
        td = mixed_batch()
        td["next", "observation"][4:] = far  # demo next-states: high / low reference value
        loss, loss_annealed = make(bc_weight=W), make(bc_weight=W, bc_anneal="selection")
        torch.manual_seed(1)
        plain = loss(td.clone())
        torch.manual_seed(1)
        annealed = loss_annealed(td.clone())
        assert float(annealed["bootstrap_ref_selected"]) == fraction
        torch.testing.assert_close(annealed["loss_bc"], plain["loss_bc"] * fraction)


def rl_sample(loss, next_td, seed):
    torch.manual_seed(seed)
    with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
        return compute_rsample_log_prob(loss.actor_network.get_dist(next_td.copy()))


def critic_loss_by_hand(loss, td, rows, seed):
    """mean over ``rows`` of sum_k (Q_k(s, a) - y)^2 with y from the drlr batch decision."""
    sub = td[rows]
    a, logp = rl_sample(loss, sub["next"], seed)
    online = ~td["is_demo"].squeeze(-1)
    s1 = sub["next", "observation"]
    q_rl, q_mu = q_by_hand(s1, a), q_by_hand(s1, torch.full_like(a, MU))
    demo_s1 = td["next", "observation"][~online]
    q_ref = q_by_hand(demo_s1, torch.full((demo_s1.shape[0], 1), MU)).mean()
    use_ref = q_ref > q_rl[online[rows]].mean()
    v = torch.where(use_ref, q_mu, q_rl) - ALPHA * logp
    y = sub["next", "reward"].squeeze(-1) + GAMMA * (~sub["next", "terminated"]).squeeze(-1) * v
    s, act = sub["observation"], sub["action"][:, 0]
    sq = sum((s @ torch.tensor(u) + v_ * act + b - y) ** 2 for u, v_, b in HEADS)
    return sq.mean(), q_ref


def test_demo_rows_in_the_critic_change_its_loss_by_the_hand_computed_amount():
    td = mixed_batch()
    all_rows, online_rows = torch.ones(6, dtype=torch.bool), ~td["is_demo"].squeeze(-1)
    loss_with, loss_without = make(demos_in_critic=True), make()
    torch.manual_seed(3)
    with_demos = loss_with(td.clone())
    torch.manual_seed(3)
    without = loss_without(td.clone())
    hand_with, q_ref = critic_loss_by_hand(make(), td, all_rows, 3)
    hand_without, _ = critic_loss_by_hand(make(), td, online_rows, 3)
    torch.testing.assert_close(with_demos["loss_qvalue"], hand_with)
    torch.testing.assert_close(without["loss_qvalue"], hand_without)
    torch.testing.assert_close(
        with_demos["loss_qvalue"] - without["loss_qvalue"], hand_with - hand_without
    )
    # the demo rows still serve the comparison: same reference value
    torch.testing.assert_close(with_demos["bootstrap_q_ref"], q_ref)


def test_demo_rows_in_the_critic_leave_the_actor_on_the_online_rows():
    td = mixed_batch()
    changed = td.clone()
    changed["next", "reward"][4:] += 100.0
    changed["action"][4:] = -changed["action"][4:]
    changed["observation"][4:] += 3.0  # what an actor term on the demo rows would read
    loss, outs = make(demos_in_critic=True), []
    for b in (td, changed):
        torch.manual_seed(5)
        outs.append(loss(b))
    assert not torch.equal(outs[0]["loss_qvalue"], outs[1]["loss_qvalue"])
    assert torch.equal(outs[0]["loss_actor"], outs[1]["loss_actor"])
    assert torch.equal(outs[0]["loss_alpha"], outs[1]["loss_alpha"])


def test_bad_options_are_one_clear_error():
    with pytest.raises(DrlrError, match="bc_weight must be >= 0"):
        make(bc_weight=-1.0)
    with pytest.raises(DrlrError, match="unknown bc_anneal"):
        make(bc_weight=1.0, bc_anneal="linear")
    with pytest.raises(DrlrError, match="needs a selection rule"):
        make("none", bc_weight=1.0, bc_anneal="selection")
    cfg = small_algo_cfg("drlr")
    cfg.update(demos_in_critic=True, demo_batch_size=0)
    with pytest.raises(DrlrError, match="demos_in_critic needs demo rows"):
        _algorithm(cfg)


# -- through the algorithm configs and the stepper -------------------------------------------------
def _algorithm(cfg):
    torch.manual_seed(0)
    demos = DemoStorage(random_transitions(40, True))
    reference = make_deterministic_actor(OBS, SPEC_2D).requires_grad_(False)
    algo = make_algorithm(
        cfg, OBS, SPEC_2D, BuildContext(demo_states=demos.states, reference=reference)
    )
    return algo, demos


def _run_steps(cfg, tmp_path, steps=4):
    algo, demos = _algorithm(cfg)
    np.random.seed(0)
    random.seed(0)
    online = make_online_replay(100, alpha=0.6, beta=0.4, scratch_dir=tmp_path)
    online.extend(
        as_transitions(TensorDict(random_transitions(60, False).exclude("is_demo"), [60]))
    )
    sampler = MixedSampler(online, demos, cfg["batch_size"], cfg["demo_batch_size"])
    stepper = AlgorithmStepper(algo, sampler, cfg.get("grad_clip"), bool(cfg.get("demos_in_loss")))
    logs = [stepper.step(None, sampler.sample()) for _ in range(steps)]
    return algo, logs, torch.rand(4)


@pytest.mark.parametrize("name", ["drlr", "drlr_td3", "ibrl_sac"])
def test_options_absent_or_off_give_identical_steps(name, tmp_path):
    absent = small_algo_cfg(name)
    for key in ("bc_weight", "bc_anneal", "demos_in_critic"):
        absent.pop(key)
    off = {**absent, "bc_weight": 0.0, "bc_anneal": "none", "demos_in_critic": False}
    (a, logs_a, rng_a), (b, logs_b, rng_b) = (
        _run_steps(c, tmp_path / str(i)) for i, c in enumerate((absent, off))
    )
    assert torch.equal(rng_a, rng_b)  # the same random stream
    for pa, pb in zip(a.loss.parameters(), b.loss.parameters(), strict=True):
        assert torch.equal(pa, pb)
    for la, lb in zip(logs_a, logs_b, strict=True):
        assert set(la.keys()) == set(lb.keys()) and "loss_bc" not in la.keys()
        assert all(torch.equal(la[k], lb[k]) for k in la.keys())
    assert a.optimizers["actor"].loss_keys == b.optimizers["actor"].loss_keys == ["loss_actor"]


def test_drlr_qfilter_config_steps_with_bc_and_demo_rows(tmp_path):
    cfg = small_algo_cfg("drlr_qfilter")
    assert cfg["bc_weight"] > 0 and cfg["demos_in_critic"] and cfg["rule"] == "drlr"
    cfg["actor_update_interval"] = 2
    algo, logs, _ = _run_steps(cfg, tmp_path, steps=2)
    assert "loss_bc" in algo.optimizers["actor"].loss_keys
    assert algo.loss.options.demos_in_critic and algo.loss.options.bc_weight == cfg["bc_weight"]
    assert {"loss_bc", "bc_filtered"} <= set(logs[0].keys())
    # step 2: the actor does not update; its terms (loss_bc included) are the last ones reported
    assert torch.equal(logs[1]["loss_bc"], logs[0]["loss_bc"])
    # drlr_qfilter is drlr plus the three keys, nothing else
    drlr = small_algo_cfg("drlr")
    differ = {k for k in {*cfg, *drlr} if cfg.get(k) != drlr.get(k)}
    assert differ == {"name", "bc_weight", "demos_in_critic", "actor_update_interval"}


def test_eval_gap_is_hybrid_minus_rl():
    metrics = {
        "rl": {"return": 1.5, "success": 0.2, "fill_rate": 0.1},
        "hybrid": {"return": 4.0, "success": 0.8, "fill_rate": 0.6},
    }
    gaps = evaluation_gaps(metrics)
    assert gaps == pytest.approx({"eval/gap/return": 2.5, "eval/gap/success": 0.6})
    assert evaluation_gaps({"rl": metrics["rl"]}) == {}
    assert evaluation_gaps({"rl": {"return": 1.0}, "hybrid": {"return": 0.0}}) == {
        "eval/gap/return": -1.0
    }


def test_a_loss_option_given_as_a_keyword_names_the_options_object():
    with pytest.raises(
        DrlrError, match=r"bc_weight are loss options: pass options=LossOptions\(bc_weight=1.0\)"
    ):
        DRLRLoss(linear_actor(), [critic(*HEADS[0])], const_policy(MU), bc_weight=1.0)


def test_loss_options_read_from_an_algo_config_take_the_defaults_for_null_keys():
    opts = LossOptions.from_config({"bc_weight": 2, "bc_filter": None, "demos_in_loss": None})
    assert opts == LossOptions(bc_weight=2.0)
    assert isinstance(opts.bc_weight, float) and opts.demos_in_loss is None
    assert (
        DRLRLoss(linear_actor(), [critic(*HEADS[0])], const_policy(MU)).options.demos_in_loss
        is False
    )
