"""env=gym: any gymnasium task from the plain CLI (docs/envs/gym.md).

The task of tests/gym_test_tasks.py is registered only when that module is imported and needs the
keyword ``goal``; its Dict observation sorts as goal (2), position (2), speed (1).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
import pytest
import torch
from conftest import FAST
from minari.data_collector.episode_buffer import EpisodeBuffer
from minari.dataset.minari_storage import MinariStorage
from tensordict.nn import TensorDictModule

from drlr import DrlrError, DrlrWarning
from drlr.cli import main
from drlr.config import compose
from drlr.config.compose import plain
from drlr.data import load_demos, read_minari
from drlr.envs import make_env, observation_layout
from drlr.envs.callable_expert import CallableExpert
from drlr.envs.gym_success import as_flag
from drlr.run.evaluation import evaluate
from drlr.run.hooks import collection_metrics

TESTS = Path(__file__).parent
MODULE, ID = "gym_test_tasks", "DrlrTestPoint-v0"
GOAL = [0.5, -0.5]
TASK = [
    "env=gym",
    f"env.imports=[{MODULE}]",
    f"env.id={ID}",
    f"+env.kwargs.goal=[{GOAL[0]},{GOAL[1]}]",
]
TRAIN = [
    *FAST,
    "algo=sac",
    "logger=csv",
    "total_frames=300",
    "init_random_frames=100",
    "collector.frames_per_batch=100",
    "eval.interval=300",
    "eval.episodes=2",
    "checkpoint.interval=300",
]


@pytest.fixture
def unregistered():
    """The test task is not registered and its module not imported (as in a fresh process)."""
    gym.registry.pop(ID, None)
    sys.modules.pop(MODULE, None)
    yield
    gym.registry.pop(ID, None)
    sys.modules.pop(MODULE, None)


def task_cfg(*overrides: str) -> dict:
    return plain(compose([*TASK, *overrides]).env)


def one_error_line(capsys, rc: int, *needles: str) -> str:
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1, err
    assert all(n in err[0] for n in needles), err[0]
    return err[0]


# ------------------------------------------------------------------------ reaching the task


def test_a_task_registered_on_import_trains_and_evaluates_through_the_cli(
    unregistered, tmp_path, capsys
):
    run = tmp_path / "run"
    rc = main(["train", *TASK, *TRAIN, f"run_dir={run}"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "rl: " in out and "success=" in out  # the task's is_success is reported
    assert "training episodes succeeded" in out
    assert (run / "metrics/scalars/eval/rl/success.csv").read_text().strip()
    # drlr eval of a run whose config imports a module needs allow_code=true (docs/security.md)
    rc = main(["eval", f"checkpoint={run}", "episodes=1"])
    one_error_line(capsys, rc, f"env.imports=[{MODULE}]", "allow_code=true")
    rc = main(["train", f"resume={run}", "total_frames=400"])
    one_error_line(capsys, rc, str(run / "config.yaml"), f"env.imports=[{MODULE}]")
    # a fresh process (the module not imported) rebuilds the env from the run's config alone
    env = {**os.environ, "PYTHONPATH": str(TESTS), "WANDB_MODE": "offline"}
    res = subprocess.run(
        [sys.executable, "-m", "drlr.cli", "eval", f"checkpoint={run}", "episodes=2"]
        + ["allow_code=true"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("rl: "))
    assert "success=" in line and "episode_length=20" in line


def test_imports_module_id_and_kwargs(unregistered):
    with pytest.raises(DrlrError, match=f"unknown environment '{ID}'.*env.imports"):
        make_env({"name": ID, "id": ID})
    with pytest.raises(DrlrError, match=r"gymnasium.make\('DrlrTestPoint-v0'.*goal.*env.kwargs"):
        make_env({"name": ID, "id": ID, "imports": [MODULE]})
    with pytest.raises(DrlrError, match="env.imports: cannot import 'no_such_module'"):
        make_env({"name": ID, "id": ID, "imports": ["no_such_module"]})
    env = make_env({"name": ID, "id": f"{MODULE}:{ID}", "kwargs": {"goal": GOAL}})
    assert env.rollout(25, break_when_any_done=False)["next", "truncated"].sum() == 1  # 20 steps
    env = make_env(task_cfg("env.max_episode_steps=7"))
    assert env.rollout(7)["next", "truncated"][-1].item() and env.rollout(7).shape == (7,)


def test_unknown_env_keys_and_project_keys_on_a_gym_id_are_one_line_errors(tmp_path, capsys):
    run = tmp_path / "run"
    rc = main(["train", *TASK, *TRAIN, "+env.reward_type=dense", f"run_dir={run}"])
    one_error_line(capsys, rc, "unknown env key 'reward_type' for env=gym", "env.kwargs")
    rc = main(["train", *TASK, *TRAIN, "env.horizon=3", f"run_dir={run}"])
    one_error_line(capsys, rc, "unknown config key 'env.horizon'")
    # env.name=<gym id> on the default (bucket loading) config would inherit its settings
    rc = main(["train", "env.name=Pendulum-v1", *TRAIN, f"run_dir={run}"])
    one_error_line(capsys, rc, "project task's keys", "use env=gym env.id=Pendulum-v1")
    assert not run.exists()


def test_nothing_is_inherited_from_the_project_tasks():
    cfg = compose(["env=gym", "env.id=Pendulum-v1"])
    assert set(cfg.env) == {
        "name",
        "id",
        "kwargs",
        "imports",
        "max_episode_steps",
        "obs_keys",
        "success_key",
        "num_envs",
        "success_on_termination",
    }
    assert cfg.env.name == "Pendulum-v1"  # the run dir's label


# ------------------------------------------------------------------------ Dict observations


def test_dict_observation_is_flattened_in_the_documented_order():
    cfg = task_cfg()
    assert observation_layout(cfg) == [("goal", 2), ("position", 2), ("speed", 1)]
    env = make_env(cfg, seed=4)
    assert env.observation_spec["observation"].shape == (5,)
    td = env.rollout(3, CallableExpert(f"{MODULE}:greedy", env))
    obs = td["observation"]
    assert torch.allclose(obs[:, 0:2], torch.tensor(GOAL))  # goal first (alphabetical)
    assert (obs[:, 2:4].abs() <= 2).all() and not torch.allclose(obs[0, 2:4], obs[1, 2:4])
    assert obs[0, 4] == 0 and obs[1, 4] > 0  # speed last: 0 after reset, then the step length
    chosen = task_cfg("env.obs_keys=[speed,goal]")
    assert observation_layout(chosen) == [("speed", 1), ("goal", 2)]
    obs = make_env(chosen, seed=4).rollout(2)["observation"]
    assert obs.shape == (2, 3) and torch.allclose(obs[:, 1:3], torch.tensor(GOAL))
    with pytest.raises(DrlrError, match="'velocity' is not an entry.*goal, position, speed"):
        make_env(task_cfg("env.obs_keys=[velocity]"))
    with pytest.raises(DrlrError, match="not a Dict: remove env.obs_keys"):
        make_env(plain(compose(["env=gym", "env.id=Pendulum-v1", "env.obs_keys=[a]"]).env))


def test_fetch_reach_sees_its_goal():
    cfg = plain(compose(["env=gym", "env.id=FetchReach-v4"]).env)
    assert observation_layout(cfg) == [
        ("achieved_goal", 3),
        ("desired_goal", 3),
        ("observation", 10),
    ]
    env = make_env(cfg, seed=0)
    td = env.rollout(50)
    assert td["observation"].shape == (50, 16) and td["next", "success"].dtype == torch.bool
    assert td["next", "truncated"][-1].item()  # the registered 50-step limit
    env.close()


# -------------------------------------------------------------------------- success from info


@pytest.mark.parametrize(
    ("success_as", "key"), [("float", "is_success"), ("bool", "success"), ("numpy", "is_success")]
)
def test_info_success_becomes_the_success_metric(success_as, key):
    cfg = task_cfg(f"+env.kwargs.success_as={success_as}")
    env = make_env(cfg, seed=1)
    td = env.rollout(40, break_when_any_done=False)  # random actions, two episodes
    pos = td["next", "observation"][:, 2:4]
    near = (pos - torch.tensor(GOAL)).norm(dim=-1) < 0.15
    assert torch.equal(td["next", "success"].reshape(-1), near)  # exactly the info flag
    greedy = CallableExpert(f"{MODULE}:greedy", env)
    metrics, _ = evaluate(greedy, env, 3)
    assert metrics["success"] == 1.0
    zero = TensorDictModule(lambda o: torch.zeros(*o.shape[:-1], 2), ["observation"], ["action"])
    still, _ = evaluate(zero, env, 3)
    assert still["success"] == 0.0  # the start is never within reach of the goal at seed 1
    batch = env.rollout(40, greedy, break_when_any_done=False)
    assert collection_metrics(batch, 0)["train/success"] == 1.0
    assert make_env(task_cfg(f"env.success_key={key}", f"+env.kwargs.success_as={success_as}"))


def test_success_values_of_every_type():
    for value in (1.0, True, 1, np.float32(1.0), np.float64(0.5), np.bool_(True), np.array([1.0])):
        assert as_flag(value) is True, value
    for value in (0.0, False, 0, np.float32(0.0), np.bool_(False), np.zeros(1), None, np.array([])):
        assert as_flag(value) is False, value


def test_a_success_key_the_task_never_reports_warns():
    with pytest.warns(DrlrWarning, match="env.success_key='done_ok'.*entries: is_success"):
        env = make_env(task_cfg("env.success_key=done_ok"))
    assert not env.rollout(5)["next", "success"].any()
    pendulum = make_env(plain(compose(["env=gym", "env.id=Pendulum-v1"]).env))
    assert "success" not in pendulum.observation_spec.keys()  # no success to report


# --------------------------------------------------------------------------------------- demos


def test_user_expert_records_demos_with_their_layout(unregistered, tmp_path, capsys):
    out = tmp_path / "demos"
    rc = main(["demos", "record", *TASK, f"expert={MODULE}:greedy", "n=3", f"out={out}"])
    assert rc == 0, capsys.readouterr().err
    meta = json.loads((out / "data" / "metadata.json").read_text())
    assert json.loads(meta["obs_keys"]) == ["goal", "position", "speed"]
    assert meta["expert"] == f"{MODULE}:greedy"
    demos = load_demos(out, (5,), (2,), observation_layout(task_cfg()))
    assert demos.shape[0] == 60 and torch.allclose(demos["observation"][:, 0:2], torch.tensor(GOAL))
    # the same dataset against an env flattening another order: one line, exit 2
    args = [*TASK, *TRAIN, "algo=rlpd", f"demos.path={out}", f"run_dir={tmp_path / 'run'}"]
    rc = main(["train", *args, "env.obs_keys=[position,goal,speed]"])
    one_error_line(
        capsys, rc, "laid out as [goal, position, speed]", "flattens [position, goal, speed]"
    )
    rc = main(
        ["demos", "record", *TASK, "expert=gym_test_tasks:nope", "n=1", f"out={tmp_path / 'x'}"]
    )
    one_error_line(capsys, rc, "has no attribute 'nope'")
    rc = main(["demos", "record", *TASK, "n=1", f"out={tmp_path / 'y'}"])
    one_error_line(capsys, rc, "pass your own as expert=module:callable")


def _episode_arrays(n: int = 30) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    done = np.zeros(n, bool)
    done[9::10] = True
    return {
        "actions": rng.uniform(-1, 1, (n, 2)).astype(np.float32),
        "rewards": rng.normal(size=n),
        "terminations": np.zeros(n, bool),
        "truncations": done,
    }


def test_npz_dict_observations_are_flattened_like_the_env(tmp_path):
    layout = observation_layout(task_cfg())
    arrays = _episode_arrays()
    n = arrays["rewards"].shape[0]
    entries = {
        "position": np.random.rand(n, 2),
        "goal": np.tile(GOAL, (n, 1)),
        "speed": np.ones((n, 1)),
    }
    np.savez(tmp_path / "d.npz", **arrays, **{f"observations/{k}": v for k, v in entries.items()})
    demos = load_demos(tmp_path / "d.npz", (5,), (2,), layout)
    kept = np.concatenate([np.arange(i, i + 9) for i in range(0, n, 10)])  # truncated ends dropped
    expected = np.concatenate([entries["goal"], entries["position"], entries["speed"]], 1)
    assert np.allclose(demos["observation"].numpy(), expected[kept])
    del entries["speed"]
    np.savez(tmp_path / "e.npz", **arrays, **{f"observations/{k}": v for k, v in entries.items()})
    with pytest.raises(DrlrError, match="no entry 'speed', which the env flattens"):
        load_demos(tmp_path / "e.npz", (5,), (2,), layout)
    with pytest.raises(DrlrError, match="is a Dict .* the env's observation is a flat vector"):
        load_demos(tmp_path / "d.npz", (5,), (2,), None)


def test_npz_key_order_mismatch_is_one_line_exit_2(unregistered, tmp_path, capsys):
    arrays = _episode_arrays()
    flat = np.random.rand(arrays["rewards"].shape[0], 5)
    np.savez(
        tmp_path / "ok.npz", **arrays, observations=flat, obs_keys=["goal", "position", "speed"]
    )
    assert (
        load_demos(tmp_path / "ok.npz", (5,), (2,), observation_layout(task_cfg())).shape[0] == 27
    )
    np.savez(
        tmp_path / "bad.npz", **arrays, observations=flat, obs_keys=["position", "goal", "speed"]
    )
    args = [*TASK, *TRAIN, "algo=rlpd", f"demos.path={tmp_path / 'bad.npz'}"]
    rc = main(["train", *args, f"run_dir={tmp_path / 'run'}"])
    one_error_line(
        capsys,
        rc,
        "bad.npz: its observations are laid out as [position, goal, speed]",
        "the env flattens [goal, position, speed]",
        "env.obs_keys=[position,goal,speed]",
    )
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_minari_dict_dataset_is_flattened_like_the_env(tmp_path):
    space = gym.make(f"{MODULE}:{ID}", goal=GOAL).observation_space
    data = tmp_path / "m" / "data"
    data.mkdir(parents=True)
    storage = MinariStorage.new(
        data, observation_space=space, action_space=gym.spaces.Box(-1, 1, (2,), np.float32)
    )
    storage.update_metadata({"dataset_id": "test/point-v0", "minari_version": minari.__version__})
    t = 6
    obs = {k: np.random.rand(t + 1, *s.shape) for k, s in space.spaces.items()}
    buffer = EpisodeBuffer(
        id=0,
        observations=obs,
        actions=np.zeros((t, 2), np.float32),
        rewards=[0.0] * t,
        terminations=[False] * t,
        truncations=[False] * (t - 1) + [True],
        infos={},
    )
    storage.update_episodes([buffer])
    demos = read_minari(tmp_path / "m", observation_layout(task_cfg("env.obs_keys=[speed,goal]")))
    assert demos["observation"].shape == (t, 3)
    assert np.allclose(demos["observation"][:, 0].numpy(), obs["speed"][:-1, 0])
    assert np.allclose(demos["next", "observation"][:, 1:].numpy(), obs["goal"][1:])


def test_reacher_expert_reaches_the_target():
    """The shipped Reacher-v5 expert ends on the target (a random policy ends ~0.2 m away)."""
    import gymnasium as gym

    from drlr.envs.reacher_expert import reach

    env = gym.make("Reacher-v5")
    returns, distances = [], []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        total = 0.0
        for _ in range(50):
            obs, reward, _, _, _ = env.step(reach(obs))
            total += reward
        returns.append(total)
        distances.append(float(np.linalg.norm(obs[8:10])))
    env.close()
    assert max(distances) < 0.01 and min(returns) > -8.0, (returns, distances)  # random: about -43


def test_default_run_dir_of_a_module_id_has_no_colon():
    from omegaconf import OmegaConf

    from drlr.run.run_dirs import default_run_dir

    cfg = OmegaConf.create(
        {"env": {"name": "my_pkg.envs:Reach-v1"}, "algo": {"name": "sac"}, "seed": 3}
    )
    path = default_run_dir(cfg)
    assert ":" not in str(path) and path.name.startswith("my_pkg.envs_Reach-v1-sac-s3-")
