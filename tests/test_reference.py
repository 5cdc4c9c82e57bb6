"""Reference policies: BC and TD3+BC learn the demos; checkpoint round trip and mismatch errors."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from drlr import DrlrError
from drlr.data import fingerprint, transitions
from drlr.reference.policy import (
    build_reference,
    load_reference,
    save_reference,
    td3bc_critic,
    train_reference,
)

SPEC = Bounded(-torch.ones(2), torch.ones(2), (2,))
FAST = {"steps": 300, "lr": 3e-3, "batch_size": 128, "gamma": 0.5, "net": {"hidden": [32, 32]}}
FAST["critic_net"] = FAST["net"]


pytestmark = pytest.mark.usefixtures("one_thread")  # tiny networks (tests/conftest.py)


def linear_expert_demos(n=256, seed=0):
    """a = clip(W s) on random states, rewarded by -||a - W s||^2: the expert is optimal."""
    g = torch.Generator().manual_seed(seed)
    s = torch.randn(n, 3, generator=g)
    w = torch.tensor([[0.5, -0.3, 0.2], [0.1, 0.4, -0.6]])
    a = (s @ w.T).clamp(-1, 1)
    done = torch.zeros(n, dtype=torch.bool)
    return transitions(
        s, a, -((a - s @ w.T) ** 2).sum(-1), s + 0.1 * a.sum(-1, keepdim=True), done, done
    )


def mse(module, demos):
    return float(
        (
            module(TensorDict({"observation": demos["observation"]}, [demos.shape[0]]))["action"]
            - demos["action"]
        )
        .pow(2)
        .mean()
    )


@pytest.mark.parametrize("kind", ["bc", "td3bc"])
def test_reference_learns_the_demos(kind):
    demos = linear_expert_demos()
    untrained = train_reference({**FAST, "kind": kind, "steps": 0}, demos, 3, SPEC, seed=0)
    mu = train_reference({**FAST, "kind": kind}, demos, 3, SPEC, seed=0)
    ratio, bound = (0.3, 0.03) if kind == "bc" else (0.7, 0.3)  # TD3+BC also maximises Q
    assert mse(mu, demos) < ratio * mse(untrained, demos) and mse(mu, demos) < bound
    assert not any(p.requires_grad for p in mu.parameters()) and not mu.training


def test_td3bc_uses_alpha_2_5_not_plain_bc():
    demos = linear_expert_demos()
    cfg = {**FAST, "kind": "td3bc", "steps": 60}
    bc_like = train_reference({**cfg, "alpha": 0.0}, demos, 3, SPEC, seed=0)
    td3bc = train_reference(cfg, demos, 3, SPEC, seed=0)
    obs = TensorDict({"observation": demos["observation"]}, [demos.shape[0]])
    assert not torch.allclose(bc_like(obs.clone())["action"], td3bc(obs.clone())["action"])


def test_td3bc_critic_sees_the_states_standardised_as_the_actor_does():
    demos = linear_expert_demos()
    actor = build_reference({"kind": "td3bc", "net": FAST["net"]}, 3, SPEC)
    states = 0.01 * demos["observation"] + 3.0  # narrow, off-centre states, like the drawer's
    actor.module[0].fit(states)
    critic = td3bc_critic(actor, 3, SPEC, FAST)
    td = TensorDict({"observation": states, "action": demos["action"]}, [demos.shape[0]])
    standardised = (states - states.mean(0)) / states.std(0)
    q_net = critic.module.net
    expected = q_net(standardised, demos["action"])
    torch.testing.assert_close(critic(td)["state_action_value"], expected)
    assert float(standardised.std(0).min()) > 0.99  # the net sees unit-variance states


def test_checkpoint_round_trip_and_mismatches(tmp_path):
    demos = linear_expert_demos()
    cfg = {**FAST, "kind": "bc", "steps": 50}
    mu = train_reference(cfg, demos, 3, SPEC, seed=0)
    fp = fingerprint(demos)
    path = save_reference(tmp_path / "ref" / "mu.pt", mu, cfg, fp, 3, SPEC)
    assert sorted(p.name for p in path.parent.iterdir()) == ["mu.pt"]  # no temp file left
    loaded = load_reference(path, 3, SPEC, fingerprint=fp)
    obs = TensorDict({"observation": torch.randn(7, 3)}, [7])
    assert torch.equal(loaded(obs.clone())["action"], mu(obs.clone())["action"])
    with pytest.raises(DrlrError, match="observations of size 3, the env has 4"):
        load_reference(path, 4, SPEC)
    with pytest.raises(DrlrError, match="box differs"):
        load_reference(path, 3, Bounded(-2 * torch.ones(2), 2 * torch.ones(2), (2,)))
    with pytest.raises(DrlrError, match="box differs"):
        load_reference(path, 3, Bounded(-torch.ones(3), torch.ones(3), (3,)))
    other = fingerprint(linear_expert_demos(seed=1))
    with pytest.raises(DrlrError, match=f"trained on demos {fp}, these are {other}"):
        load_reference(path, 3, SPEC, fingerprint=other)
    with pytest.raises(DrlrError, match="not found"):
        load_reference(tmp_path / "missing.pt", 3, SPEC)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(DrlrError, match="not a drlr reference checkpoint"):
        load_reference(tmp_path / "junk.pt", 3, SPEC)


def test_bad_inputs_are_one_line_errors():
    demos = linear_expert_demos()
    with pytest.raises(DrlrError, match="unknown reference kind"):
        train_reference({"kind": "gail"}, demos, 3, SPEC)
    with pytest.raises(DrlrError, match="use demos recorded on this task"):
        train_reference({"kind": "bc"}, demos, 5, SPEC)


# ------------------------------------------------------------- robustness options (ref/bc.yaml)


def episodes_demos(n_ep=5, length=20, seed=0):
    """``linear_expert_demos`` cut into ``n_ep`` episodes (``done`` at each end, no episode column)."""
    demos = linear_expert_demos(n_ep * length, seed)
    ends = (torch.arange(n_ep * length) % length == length - 1).reshape(-1, 1)
    demos["next", "done"], demos["next", "truncated"] = ends, ends.clone()
    return demos


def test_observation_and_action_normalisation():
    from drlr.reference.policy import Standardize, action_weights, bc_loss

    s = torch.randn(500, 3) * torch.tensor([10.0, 0.1, 1.0]) + torch.tensor([5.0, -2.0, 0.0])
    norm = Standardize(3)
    norm.fit(s)
    z = norm(s)
    assert torch.allclose(z.mean(0), torch.zeros(3), atol=1e-5)
    assert torch.allclose(z.std(0), torch.ones(3), atol=1e-5)
    assert torch.allclose(z * norm.std + norm.mean, s, atol=1e-4)  # the round trip
    a = torch.randn(500, 2) * torch.tensor([1.0, 0.05])
    w = action_weights(a, normalize=True)
    pred = torch.zeros_like(a)
    # the weighted error is the error on standardised actions (per-dim unit variance)
    standardised = ((pred - a) / a.std(0)).pow(2).sum(-1).mean()
    assert torch.allclose(bc_loss(lambda x: x, pred, a, w), standardised, rtol=1e-4)
    assert torch.equal(action_weights(a, normalize=False), torch.ones(2))


def test_normalisation_is_part_of_the_checkpoint(tmp_path):
    demos = linear_expert_demos()
    demos["observation"] = demos["observation"] * 100 + 7
    cfg = {**FAST, "kind": "bc", "steps": 20}
    mu = train_reference(cfg, demos, 3, SPEC, seed=0)
    norm = mu.module[0]
    assert torch.allclose(norm.mean, demos["observation"].mean(0))
    path = save_reference(tmp_path / "mu.pt", mu, cfg, None, 3, SPEC)
    assert torch.equal(load_reference(path, 3, SPEC).module[0].std, norm.std)
    raw = train_reference({**cfg, "normalize_obs": False}, demos, 3, SPEC, seed=0)
    assert torch.equal(raw.module[0].mean, torch.zeros(3))


def test_episodes_split_whole_and_rotate_over_members():
    from drlr.reference.policy import episode_ids, split_episodes

    demos = episodes_demos(n_ep=5, length=20)
    ids = episode_ids(demos)
    assert ids.tolist() == [i // 20 for i in range(100)]
    held = []
    for member in range(3):
        train, val = split_episodes(demos, 1, member, torch.Generator().manual_seed(4))
        assert train.shape[0] == 80 and val.shape[0] == 20
        v = episode_ids(demos)[torch.isin(demos["observation"][:, 0], val["observation"][:, 0])]
        assert v.unique().numel() == 1  # one whole episode held out
        held.append(int(v[0]))
    assert len(set(held)) == 3  # each member validates on other episodes
    with pytest.raises(DrlrError, match="leaves no training episode"):
        train_reference({**FAST, "val_episodes": 5}, demos, 3, SPEC)


def test_early_stopping_keeps_the_best_validation_step():
    from drlr.reference.policy import BestSnapshot, fit_bc

    net = torch.nn.Linear(1, 1)
    best = BestSnapshot()
    for step, (loss, w) in enumerate([(3.0, 1.0), (1.0, 2.0), (2.0, 3.0)], start=1):
        net.weight.data.fill_(w)
        best.offer(step * 10, loss, net)
    best.restore(net)
    assert best.step == 20 and best.loss == 1.0 and float(net.weight.detach()) == 2.0

    # a real fit: the restored net scores the best of the recorded validation losses
    demos = episodes_demos(n_ep=5, length=40)
    train, val = demos[:160], demos[160:]
    from drlr.reference.policy import bc_loss, build_reference

    mu = build_reference(FAST, 3, SPEC)
    cfg = {**FAST, "steps": 200, "val_interval": 20, "lr": 3e-2}
    best = fit_bc(mu.module, train, val, cfg, torch.Generator().manual_seed(0))
    assert [s for s, _ in best.history] == list(range(20, 201, 20))
    assert best.loss == min(loss for _, loss in best.history)
    w = torch.ones(2)
    with torch.no_grad():
        restored = float(bc_loss(mu.module, val["observation"], val["action"], w))
    assert restored == pytest.approx(best.loss, rel=1e-5)


def test_ensemble_is_the_mean_of_its_members(tmp_path):
    from drlr.reference.policy import members

    demos = episodes_demos(n_ep=4, length=32)
    cfg = {**FAST, "kind": "bc", "steps": 100, "ensemble": 3, "val_episodes": 1}
    mu = train_reference(cfg, demos, 3, SPEC, seed=0)
    nets = members(mu)
    assert len(nets) == 3 and len(mu.fit_report) == 3
    obs = torch.randn(9, 3)
    out = mu(TensorDict({"observation": obs}, [9]))["action"]
    each = torch.stack([m(obs) for m in nets])
    assert out.shape == (9, 2)
    assert torch.allclose(out, each.mean(0)) and (each[0] - each[1]).abs().max() > 1e-3
    path = save_reference(tmp_path / "ens.pt", mu, cfg, None, 3, SPEC)
    loaded = load_reference(path, 3, SPEC)
    assert torch.equal(loaded(TensorDict({"observation": obs}, [9]))["action"], out)
    with pytest.raises(DrlrError, match="ref.ensemble=0"):
        train_reference({**cfg, "ensemble": 0}, demos, 3, SPEC)


def test_input_noise_and_weight_decay_regularise():
    demos = linear_expert_demos()
    cfg = {**FAST, "kind": "bc", "steps": 200}
    plain_fit = train_reference(cfg, demos, 3, SPEC, seed=0)
    noisy = train_reference({**cfg, "input_noise": 0.5}, demos, 3, SPEC, seed=0)
    decayed = train_reference({**cfg, "weight_decay": 1.0}, demos, 3, SPEC, seed=0)
    norm = lambda m: sum(float(p.pow(2).sum()) for p in m.parameters())  # noqa: E731
    assert mse(plain_fit, demos) < mse(noisy, demos) < 0.1  # noise blurs the fit, a little
    assert norm(decayed) < 0.9 * norm(plain_fit)


# ------------------------------------------------------------------ the run checks mu at step 0


def _csv_rows(path):
    return [tuple(map(float, line.split(","))) for line in path.read_text().splitlines() if line]


def test_a_run_logs_its_reference_alone_at_step_0_and_not_on_resume(tmp_path, capsys):
    from omegaconf import OmegaConf

    from drlr.config import compose
    from drlr.demos import record_demos
    from drlr.envs import make_env
    from drlr.run.reference_eval import reference_metrics
    from drlr.run.training import TrainingRun

    env_cfg = OmegaConf.to_container(compose(["env=mountain_car"]).env, resolve=True)
    demos, _ = record_demos(env_cfg, 2, tmp_path / "demos", seed=0)
    run_dir = tmp_path / "run"
    args = [
        "env=mountain_car",
        "algo=drlr",
        f"demos.path={demos}",
        "ref.steps=300",
        "ref.lr=3e-3",
        "ref.net.hidden=[32,32]",
        "reference.eval_episodes=2",
        "total_frames=200",
        "init_random_frames=100",
        "collector.frames_per_batch=100",
        "algo.utd=0.05",
        "algo.batch_size=32",
        "algo.actor_net.hidden=[32,32]",
        "algo.critic_net.hidden=[32,32]",
        "eval.interval=0",
        "checkpoint.interval=200",
        "logger=csv",
        "progress=false",
        "seed=3",
        f"run_dir={run_dir}",
    ]
    run = TrainingRun(compose(args))
    printed = capsys.readouterr().out
    run.train()
    scalars = run_dir / "metrics" / "scalars" / "ref"
    logged = {p.stem: _csv_rows(p) for p in scalars.glob("*.csv")}
    assert {"return", "success"} <= set(logged) and all(r[0][0] == 0 for r in logged.values())
    # the logged numbers are the saved reference's, evaluated on the run's eval env (seed + 10,000)
    env = make_env(env_cfg, seed=3 + 10_000)
    again = reference_metrics(run.reference, env, 2, success_on_termination=True)
    assert logged["return"][0][1] == pytest.approx(again["ref/return"], rel=1e-5)
    assert logged["success"][0][1] == again["ref/success"]
    assert "reference policy alone over 2 eval episodes: return" in printed

    resumed = TrainingRun(compose([f"resume={run_dir}", "total_frames=300"]), run_dir)
    assert resumed.reference_eval == {}
    resumed.train()
    assert len(_csv_rows(scalars / "return.csv")) == 1  # not evaluated again on resume


def test_the_reference_is_scored_over_eval_episodes_unless_told_otherwise():
    from drlr.config import compose
    from drlr.run.reference_eval import reference_eval_episodes

    assert reference_eval_episodes(compose(["eval.episodes=20"])) == 20  # mu and pi alike
    assert reference_eval_episodes(compose(["eval.episodes=20", "reference.eval_episodes=3"])) == 3
    assert reference_eval_episodes(compose(["reference.eval_episodes=0"])) == 0  # off


def test_task_defaults_fill_the_reference_keys_left_null():
    from drlr.config import compose
    from drlr.config.compose import plain
    from drlr.reference.policy import task_ref_config

    def noise(*overrides):
        cfg = compose(list(overrides))
        return task_ref_config(plain(cfg.ref), plain(cfg.env))["input_noise"]

    assert noise("env=bucket_loading") == 0.1
    assert noise("env=open_drawer") == 0.03
    assert noise("env=open_drawer", "ref.input_noise=0.2") == 0.2  # the command line wins
    assert noise("env=pendulum") is None  # no task default: no noise
    cfg = compose(["env=open_drawer"])
    assert task_ref_config(plain(cfg.ref), plain(cfg.env))["ensemble"] == 5
