"""pi starts at mu: ``algo.pretrain_steps`` (pi regressed onto mu before RL), ``algo.obs_norm``
(pi's input standardised with the demo statistics) and ``algo.critic_warmup_steps`` (the critic
trains alone first). Each off by default; hand-computed where a number can be."""

from __future__ import annotations

import pytest
import torch
from small_algos import OBS, SPEC, random_transitions, small_algo_cfg
from tensordict import TensorDict

from drlr import DrlrError
from drlr.data import DemoStorage, MixedSampler, as_transitions, make_online_replay
from drlr.losses import BuildContext, make_algorithm
from drlr.modules.nets import make_deterministic_actor
from drlr.run.actor_pretrain import PretrainSettings, deterministic_action, pretrain_actor
from drlr.run.updates import AlgorithmStepper


def _build(name: str, demos=None, **overrides):
    torch.manual_seed(0)
    demos = demos if demos is not None else DemoStorage(random_transitions(40, True))
    cfg = {**small_algo_cfg(name), **overrides}
    reference = make_deterministic_actor(OBS, SPEC).requires_grad_(False)
    ctx = BuildContext(demo_states=demos.states, reference=reference)
    return make_algorithm(cfg, OBS, SPEC, ctx), demos, cfg, reference


def _actor_weights(algo) -> torch.Tensor:
    values = algo.loss.actor_network_params.flatten_keys().values()
    return torch.cat([p.detach().reshape(-1) for p in values if p.requires_grad])


def _mu(reference, obs):
    return reference(TensorDict({"observation": obs}, obs.shape[:-1]))["action"]


# ------------------------------------------------------------------------------ pretraining


@pytest.mark.parametrize("name", ["drlr", "drlr_td3"])
def test_the_first_pretraining_loss_is_the_hand_computed_objective(name):
    algo, demos, _, reference = _build(name, actor_net={"hidden": [16, 16]})  # no dropout
    obs, seed = demos.demos["observation"], 5
    idx = torch.randint(
        obs.shape[0], (obs.shape[0],), generator=torch.Generator().manual_seed(seed)
    )
    with torch.no_grad():
        expected = deterministic_action(algo.loss, obs[idx]) - _mu(reference, obs[idx])
        expected = float(expected.pow(2).sum(-1).mean())
    settings = PretrainSettings(steps=1, target="reference", noise=0.0, batch_size=256)
    out = pretrain_actor(algo, demos.demos, reference, settings, seed)
    assert out["pretrain/loss_first"] == pytest.approx(expected, rel=1e-6)


def test_pretraining_brings_pi_to_mu_and_leaves_the_random_streams_alone():
    algo, demos, _, reference = _build("drlr")
    obs = demos.demos["observation"]
    with torch.no_grad():
        before = float((deterministic_action(algo.loss, obs) - _mu(reference, obs)).pow(2).mean())
    rng = torch.get_rng_state()
    settings = PretrainSettings(steps=400, target="reference", noise=0.0, batch_size=64, lr=3e-3)
    out = pretrain_actor(algo, demos.demos, reference, settings, 0)
    assert torch.equal(torch.get_rng_state(), rng)
    with torch.no_grad():
        after = float((deterministic_action(algo.loss, obs) - _mu(reference, obs)).pow(2).mean())
    assert after < 0.05 * before and out["pretrain/loss_last"] < 0.05 * out["pretrain/loss_first"]
    # the exploration policy acts with the same (pretrained) module
    with torch.no_grad():
        acted = algo.eval_policy(TensorDict({"observation": obs}, [obs.shape[0]]))["action"]
    assert torch.allclose(acted, deterministic_action(algo.loss, obs))


def test_pretraining_on_the_demo_actions_and_the_td3_target_actor():
    algo, demos, _, _ = _build("drlr_td3", actor_net={"hidden": [64, 64]})
    settings = PretrainSettings(steps=500, target="demos", noise=0.0, batch_size=64, lr=3e-3)
    out = pretrain_actor(algo, demos.demos, None, settings, 0)  # 40 random actions, memorised
    assert out["pretrain/loss_last"] < 0.2 * out["pretrain/loss_first"]
    loss = algo.loss
    for key, value in loss.actor_network_params.flatten_keys().items():
        assert torch.equal(loss.target_actor_network_params.flatten_keys()[key], value)


def test_pretraining_settings_and_their_errors():
    algo_cfg = {"name": "drlr", "pretrain_steps": 10, "actor_lr": 1e-3}
    settings = PretrainSettings.of(algo_cfg, {"input_noise": 0.03}, has_reference=True)
    assert (settings.steps, settings.target, settings.noise, settings.lr) == (
        10,
        "reference",
        0.03,
        1e-3,
    )
    assert PretrainSettings.of({"name": "rlpd"}, {}, has_reference=False).target == "demos"
    with pytest.raises(DrlrError, match="needs a reference policy"):
        PretrainSettings.of({"name": "rlpd", "pretrain_target": "reference"}, {}, False)
    with pytest.raises(DrlrError, match="unknown algo.pretrain_target"):
        PretrainSettings.of({"name": "drlr", "pretrain_target": "mu"}, {}, True)
    algo, _, _, reference = _build("drlr")
    with pytest.raises(DrlrError, match="needs demonstrations"):
        pretrain_actor(algo, None, reference, settings, 0)


# ------------------------------------------------------------------------ observation norm


@pytest.mark.parametrize("name", ["drlr", "drlr_td3"])
def test_obs_norm_demo_feeds_pi_the_standardised_state(name):
    algo, demos, _, _ = _build(name, obs_norm="demo", actor_net={"hidden": [16, 16]})
    states = demos.states
    obs = torch.randn(5, OBS)
    net = (
        algo.loss.actor_network.module[0].module
        if name == "drlr"
        else algo.loss.actor_network.module
    )
    norm, rest = net[0], net[1:]
    assert torch.allclose(norm.mean, states.mean(0)) and torch.allclose(norm.std, states.std(0))
    with torch.no_grad():
        by_hand = rest((obs - states.mean(0)) / states.std(0))
        through = net(obs)
    by_hand, through = (by_hand[0], through[0]) if name == "drlr" else (by_hand, through)
    assert torch.allclose(through, by_hand)


def test_obs_norm_needs_demos_and_a_known_choice():
    cfg = {**small_algo_cfg("sac"), "obs_norm": "demo"}
    with pytest.raises(DrlrError, match="obs_norm=demo standardises with the demo states"):
        make_algorithm(cfg, OBS, SPEC, BuildContext())
    with pytest.raises(DrlrError, match="unknown algo.obs_norm"):
        make_algorithm({**small_algo_cfg("sac"), "obs_norm": "running"}, OBS, SPEC, BuildContext())


# ------------------------------------------------------------------------- critic warm-up


def test_the_critic_warms_up_alone_then_the_actor_moves(tmp_path):
    algo, demos, cfg, _ = _build("drlr", critic_warmup_steps=3)
    online = make_online_replay(100, alpha=0.0, beta=0.4, scratch_dir=tmp_path / "mm")
    online.extend(
        as_transitions(TensorDict(random_transitions(60, False).exclude("is_demo"), [60]))
    )
    sampler = MixedSampler(online, demos, cfg["batch_size"], cfg["demo_batch_size"])
    stepper = AlgorithmStepper(algo, sampler, cfg.get("grad_clip"), False)
    critic = lambda: torch.cat([p.detach().reshape(-1) for p in algo.optimizers["critic"].params])  # noqa: E731
    alpha0 = float(algo.loss.log_alpha.detach())
    for _ in range(3):
        actor0, critic0 = _actor_weights(algo), critic()
        stepper.step(None, sampler.sample())
        assert torch.equal(_actor_weights(algo), actor0) and not torch.equal(critic(), critic0)
    assert float(algo.loss.log_alpha.detach()) == alpha0
    actor0 = _actor_weights(algo)
    stepper.step(None, sampler.sample())  # step 3: the actor and the temperature step
    assert not torch.equal(_actor_weights(algo), actor0)
    assert float(algo.loss.log_alpha.detach()) != alpha0 or algo.loss.fixed_alpha
    assert [g.start for g in algo.optimizers.values()] == [0] + [3] * (len(algo.optimizers) - 1)


# ------------------------------------------------------- plain BC rows, TD3+BC normalisation


def test_bc_filter_none_keeps_every_row_with_a_target():
    from test_qfilter import MU, W, make, mixed_batch

    td = mixed_batch()
    loss = make(bc_weight=W, bc_filter="none")
    out = loss(td)
    s, a = td["observation"], td["action"]
    pi = torch.tanh(0.5 * s[:, :1])
    a_star = torch.where(td["is_demo"], a, torch.full_like(a, MU))
    torch.testing.assert_close(out["loss_bc"], W * (pi - a_star).pow(2).sum(-1).mean())
    assert float(out["bc_filtered"]) == 1.0


def test_q_normalize_scales_the_actor_loss_by_alpha_over_mean_abs_q():
    from test_qfilter import make, mixed_batch

    td = mixed_batch()
    plain, scaled = make(), make(q_normalize=2.5)
    plain.load_state_dict(scaled.state_dict())
    torch.manual_seed(3)
    base, _ = plain.actor_loss(td.clone())
    torch.manual_seed(3)
    a, _ = plain._pi_sample(td.clone())
    obs = td["observation"]
    q = plain._critic_q(plain._cached_detached_qvalue_params, obs, a).min(0)[0]
    torch.manual_seed(3)
    out, _ = scaled.actor_loss(td.clone())
    lam = 2.5 / q.abs().mean()
    # the per-row loss times lambda, then the same online-row mean
    torch.testing.assert_close(out, base * lam)


def test_actor_term_options_refuse_bad_values():
    from test_qfilter import make

    with pytest.raises(DrlrError, match="unknown bc_filter"):
        make(bc_filter="maybe")
    with pytest.raises(DrlrError, match="q_normalize must be >= 0"):
        make(q_normalize=-1.0)


def test_drlr_plus_is_drlr_with_the_study6_options():
    """The named configuration of results/study6/pi-episodes: the paper's DRLR plus seven keys."""
    from drlr.config.compose import compose, plain

    options = {
        "obs_norm": "demo",
        "pretrain_steps": 3000,
        "critic_warmup_steps": 2000,
        "bc_weight": 1.0,
        "bc_filter": "none",
        "q_normalize": 2.5,
        "pi_episodes": 0.5,
    }
    plus = plain(compose(["algo=drlr_plus"]).algo)
    drlr = plain(compose(["algo=drlr", *(f"algo.{k}={v}" for k, v in options.items())]).algo)
    assert plus == {**drlr, "name": "drlr_plus"}
    assert plain(compose(["algo=drlr"]).algo)["pretrain_steps"] == 0  # the paper's method: off


def test_bc_target_demos_clones_the_demonstrator_on_demo_rows_only():
    from test_qfilter import W, make, mixed_batch

    td = mixed_batch()
    loss = make(bc_weight=W, bc_filter="none", bc_target="demos")
    out = loss(td)
    s, a, demo = td["observation"], td["action"], td["is_demo"].reshape(-1)
    pi = torch.tanh(0.5 * s[:, :1])
    err = (pi - a).pow(2).sum(-1)
    torch.testing.assert_close(out["loss_bc"], W * torch.where(demo, err, 0.0).mean())
    assert float(out["bc_filtered"]) == pytest.approx(float(demo.float().mean()))
    with pytest.raises(DrlrError, match="unknown bc_target"):
        make(bc_target="mu")


def test_actor_rl_weight_scales_the_rl_term_and_zero_leaves_bc_alone():
    """The BC-only control arm: the same steps, the actor's RL term (alpha log pi - Q) off."""
    from test_qfilter import W, make, mixed_batch

    td = mixed_batch()
    full, half, control = make(bc_weight=W), make(bc_weight=W, actor_rl_weight=0.5), None
    control = make(bc_weight=W, actor_rl_weight=0.0)
    for other in (half, control):
        other.load_state_dict(full.state_dict())
    outs = []
    for loss in (full, half, control):
        torch.manual_seed(3)
        outs.append(loss(td.clone()))
    torch.testing.assert_close(outs[1]["loss_actor"], 0.5 * outs[0]["loss_actor"])
    assert float(outs[2]["loss_actor"]) == 0.0
    torch.testing.assert_close(outs[2]["loss_bc"], outs[0]["loss_bc"])
    outs[2]["loss_actor"].backward()  # no RL gradient reaches pi
    assert all(
        p.grad is None or not p.grad.any() for p in control.actor_network_params.values(True, True)
    )
    with pytest.raises(DrlrError, match="leaves the actor no loss"):
        make(actor_rl_weight=0.0)
    with pytest.raises(DrlrError, match="actor_rl_weight must be >= 0"):
        make(bc_weight=W, actor_rl_weight=-1.0)
