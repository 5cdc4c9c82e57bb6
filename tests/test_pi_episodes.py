"""``algo.pi_episodes``: a fraction of the training episodes is acted by pi alone
(:mod:`drlr.selection.pi_episodes`), the rest by the selection rule."""

from __future__ import annotations

import pytest
import torch
from conftest import FAST, run_cli
from small_algos import OBS, SPEC, random_transitions, small_algo_cfg
from tensordict import TensorDict

from drlr import DrlrError
from drlr.config.schema import config_errors
from drlr.data import DemoStorage
from drlr.envs import make_env
from drlr.losses import BuildContext, make_algorithm
from drlr.modules.nets import make_deterministic_actor
from drlr.run.hooks import pi_episode_metrics
from drlr.run.interval_log import Weighted
from drlr.selection import ActionSelector
from drlr.selection.pi_episodes import PiEpisodes, pi_episodes_fraction, training_transforms

BUCKET = {"name": "bucket_loading", "horizon": 20, "reward_window": 5}  # 20-step episodes


def _bucket(fraction: float, num_envs: int):
    return make_env(BUCKET, num_envs=num_envs, seed=0, extra_transforms=(PiEpisodes(fraction),))


def test_the_flag_is_drawn_at_each_reset_and_held_through_the_episode():
    torch.manual_seed(0)
    env = _bucket(0.5, num_envs=3)
    rollout = env.rollout(200, break_when_any_done=False)  # 10 episodes per env
    flag = rollout["pi_episode"][..., 0]
    starts = rollout["is_init"][..., 0]
    assert bool(starts[:, 0].all()) and int(starts.sum()) == 30
    changed = flag[:, 1:] != flag[:, :-1]
    assert not bool((changed & ~starts[:, 1:]).any())  # it changes only where an episode starts
    per_episode = flag[starts]
    assert 0 < int(per_episode.sum()) < 30  # some episodes are pi's, some the selector's
    assert bool((rollout["next", "pi_episode"] == rollout["pi_episode"]).all())


def test_the_draw_is_torch_rand_below_the_fraction():
    torch.manual_seed(7)
    expected = torch.rand(4, 1) < 0.3  # what the transform draws at the first reset
    torch.manual_seed(7)
    assert torch.equal(_bucket(0.3, num_envs=4).reset()["pi_episode"], expected)
    assert bool(_bucket(1.0, num_envs=4).reset()["pi_episode"].all())
    assert not bool(_bucket(0.0, num_envs=4).reset()["pi_episode"].any())


def test_a_partial_reset_redraws_only_the_envs_being_reset():
    env = _bucket(0.5, num_envs=2)
    td = env.reset()
    td["pi_episode"] = torch.tensor([[True], [False]])
    td["_reset"] = torch.tensor([[False], [True]])
    for _ in range(20):
        out = env.reset(td.clone())
        assert bool(out["pi_episode"][0])  # env 0 keeps its flag
    draws = torch.stack([env.reset(td.clone())["pi_episode"][1] for _ in range(40)])
    assert 0 < int(draws.sum()) < 40  # env 1 draws anew


def _selector(name: str) -> ActionSelector:
    torch.manual_seed(0)
    demos = DemoStorage(random_transitions(40, True))
    reference = make_deterministic_actor(OBS, SPEC).requires_grad_(False)
    algo = make_algorithm(
        small_algo_cfg(name), OBS, SPEC, BuildContext(demo_states=demos.states, reference=reference)
    )
    (selector,) = [m for m in algo.exploration_policy.modules() if isinstance(m, ActionSelector)]
    return selector


@pytest.mark.parametrize("name", ["drlr", "drlr_td3"])
def test_flagged_rows_act_with_pi_where_the_rule_takes_mu(name):
    selector = _selector(name)
    selector.demo_value.fill_(1e6)  # the demo side wins every comparison: mu everywhere
    obs = torch.randn(6, OBS)
    plain = selector(TensorDict({"observation": obs}, [6]))
    assert bool(plain["ref_selected"].all())
    flags = torch.tensor([True, False, True, False, False, True]).unsqueeze(-1)
    torch.manual_seed(1)
    out = selector(TensorDict({"observation": obs, "pi_episode": flags}, [6]))
    assert torch.equal(out["ref_selected"], ~flags)
    torch.manual_seed(1)
    pi_alone = TensorDict({"observation": obs}, [6])
    selector.mode = "rl"
    a_pi = selector(pi_alone)["action"]
    rows = flags[:, 0]
    assert torch.equal(out["action"][rows], a_pi[rows])  # pi's own (sampled) action
    assert torch.equal(out["action"][~rows], plain["action"][~rows])  # mu's


def test_the_metrics_count_only_the_episodes_pi_acted_alone():
    done = torch.tensor([True, False, True, True, False, True]).unsqueeze(-1)
    flat = TensorDict(
        {
            "pi_episode": torch.tensor([True, True, False, True, False, False]).unsqueeze(-1),
            "next": {
                "done": done,
                "episode_reward": torch.tensor([5.0, 0, 1.0, 3.0, 0, 2.0]).unsqueeze(-1),
                "success": torch.tensor([True, False, True, False, False, True]).unsqueeze(-1),
            },
        },
        [6],
    )
    out = pi_episode_metrics(flat, success_on_termination=False)
    # pi's episodes that ended: rows 0 (return 5, success) and 3 (return 3, failure)
    assert out["train/pi_episode_return"] == Weighted(torch.tensor(4.0), 2)
    assert out["train/pi_episode_success"] == Weighted(torch.tensor(0.5), 2)
    flat["pi_episode"] = torch.zeros(6, 1, dtype=torch.bool)
    assert pi_episode_metrics(flat, False) == {}
    assert pi_episode_metrics(flat.exclude("pi_episode"), False) == {}


def test_settings_and_their_errors():
    assert training_transforms({"pi_episodes": 0.0}) == () == training_transforms({})
    (t,) = training_transforms({"pi_episodes": 0.25})
    assert isinstance(t, PiEpisodes) and t.fraction == 0.25
    with pytest.raises(DrlrError, match=r"algo.pi_episodes=1.5 .* in \[0, 1\]"):
        pi_episodes_fraction({"pi_episodes": 1.5})
    assert config_errors({"algo": {"pi_episodes": -0.1}})[0].startswith("algo.pi_episodes=-0.1")
    assert config_errors({"algo": {"pi_episodes": 0.5, "rule": "none"}})[0].startswith(
        "algo.pi_episodes=0.5 makes pi act alone in some episodes"
    )
    assert config_errors({"algo": {"pi_episodes": 0.5, "rule": "drlr"}}) == []


def _column(run, key):
    path = run / "metrics" / "scalars" / f"{key}.csv"
    return [float(line.split(",")[1]) for line in path.read_text().splitlines() if line]


def test_a_run_with_every_episode_pi_alone_never_acts_with_mu(tmp_path):
    run = tmp_path / "run"
    res = run_cli(
        "train",
        *FAST,
        "env=bucket_loading",
        "env.horizon=30",
        "env.reward_window=5",
        "algo=drlr",
        "algo.pi_episodes=1.0",
        "collector=single",
        "threads=1",
        "total_frames=300",
        "init_random_frames=0",
        "eval.interval=300",
        "eval.episodes=1",
        "log_interval=30",
        "logger=csv",
        "ref.steps=50",
        "ref.net.hidden=[16]",
        "reference.eval_episodes=0",
        f"run_dir={run}",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert set(_column(run, "acting/ref_selected")) == {0.0}
    returns = _column(run, "train/pi_episode_return")
    assert len(returns) >= 3 and returns == _column(run, "train/episode_return")
