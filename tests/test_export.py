"""``drlr export``: a trained policy as one file that runs without drlr (docs/deploy.md).

A tiny DRLR run on Pendulum (its own BC reference, 200 frames) is exported as the RL policy and
as the hybrid, to ONNX and TorchScript. Each file is loaded in a fresh interpreter that never
imports drlr (ONNX: not even torch), on observations the export check never saw, and its actions
must equal the torch policy's (TorchRL's actor under deterministic exploration, and drlr's
``ActionSelector`` called state by state) within 1e-5. A tiny IBRL run covers the TD3 family
(deterministic actor with dropout, IBRL's rule); bad input ends with one line and exit 2.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import FAST
from pendulum_demos import write_pendulum_demos
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from drlr.cli import main
from drlr.config import compose
from drlr.envs import make_env
from drlr.run.inference import load_agent
from drlr.run.training import TrainingRun

BASE = [
    *FAST,
    "logger=csv",
    "collector.frames_per_batch=100",
    "init_random_frames=100",
    "ref.steps=20",
    "reference.eval_episodes=0",
    "eval.interval=0",
    "checkpoint.interval=200",
    "log_interval=100",
    "total_frames=200",
]
TRAIN = ["env=pendulum", *BASE]
SMALL_DEMO_BATCHES = ("algo.demo_batch_size=8", "algo.compare_batch_size=8")

# Runs in a fresh interpreter: the file alone, with the deployment-side libraries only.
LOADER = r"""
import json, sys
import numpy as np
path, fmt, obs_file = sys.argv[1:4]
obs = np.load(obs_file)
if fmt == "onnx":
    import onnxruntime as ort
    session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    names = [o.name for o in session.get_outputs()]
    outs = session.run(None, {"observation": obs})
else:
    import torch
    module = torch.jit.load(path)
    with torch.no_grad():
        out = module(torch.from_numpy(obs))
    outs = [t.numpy() for t in out] if isinstance(out, tuple) else [out.numpy()]
    names = ["action", "ref_selected"][: len(outs)]
np.save(obs_file + ".out.npy", outs[0])
if len(outs) > 1:
    np.save(obs_file + ".ref.npy", outs[1])
mods = [m for m in ("drlr", "torchrl", "tensordict", "torch") if m in sys.modules]
print(json.dumps({"names": names, "modules": mods}))
"""


def _train(root: Path, name: str, *overrides: str) -> Path:
    run_dir = root / name
    cfg = compose([*TRAIN, *overrides, f"demos.path={root / 'demos.npz'}", f"run_dir={run_dir}"])
    assert TrainingRun(cfg).train()["frames"] == 200
    return run_dir


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Tiny DRLR (a 2-member reference ensemble), IBRL (twin critics: a deterministic target) and
    SAC runs on Pendulum."""
    root = tmp_path_factory.mktemp("export")
    write_pendulum_demos(root / "demos.npz")
    return {
        "drlr": _train(root, "drlr", "algo=drlr", "ref.ensemble=2", *SMALL_DEMO_BATCHES),
        "ibrl": _train(root, "ibrl", "algo=ibrl", "algo.num_qvalue_nets=2", *SMALL_DEMO_BATCHES),
        "sac": _train(root, "sac", "algo=sac"),
    }


def _fresh_observations() -> torch.Tensor:
    """Pendulum states from another seed than the export check's, and some demo-like ones."""
    env = make_env({"name": "Pendulum-v1", "max_episode_steps": 50}, seed=123)
    torch.manual_seed(123)
    obs = env.rollout(100, break_when_any_done=False)["observation"]
    env.close()
    return obs


@torch.no_grad()
def _torch_actions(run: Path, policy: str, obs: torch.Tensor, allow_code: bool = False):
    """(actions, reference chosen) of the run's torch policy; the hybrid one state at a time
    against the full demo mean of Q'(s', mu(s')) (the value the exported file stores)."""
    algorithm, _, _, _ = load_agent(run, allow_code)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        if policy == "rl":
            td = TensorDict({"observation": obs}, obs.shape[:1])
            return algorithm.eval_policy(td)["action"], None
        selector = algorithm.extras["eval_policies"]["hybrid"]
        if selector.rule == "drlr":
            demo = selector.demo_states
            selector.demo_value.copy_(selector._q(demo, selector._mu(demo), None).mean())
        rows = [selector(TensorDict({"observation": o[None]}, [1])) for o in obs]
    return torch.cat([r["action"] for r in rows]), torch.cat([r["ref_selected"] for r in rows])


def _load_elsewhere(path: Path, fmt: str, obs: torch.Tensor, tmp_path: Path):
    obs_file = tmp_path / f"{path.name}.obs.npy"
    np.save(obs_file, obs.numpy())
    res = subprocess.run(
        [sys.executable, "-I", "-c", LOADER, str(path), fmt, str(obs_file)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    info = json.loads(res.stdout.strip().splitlines()[-1])
    ref = Path(f"{obs_file}.ref.npy")
    return np.load(f"{obs_file}.out.npy"), (np.load(ref) if ref.exists() else None), info


def _export(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(["export", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_exported_drlr_policies_match_torch_without_drlr(runs, fmt, tmp_path, capsys):
    if fmt == "onnx":
        pytest.importorskip("onnxruntime", reason="pip install 'drlr[export]'")
    obs = _fresh_observations()
    for policy in ("rl", "hybrid"):
        out = tmp_path / f"{policy}.{fmt}"
        rc, stdout, err = _export(
            capsys, f"checkpoint={runs['drlr']}", f"format={fmt}", f"policy={policy}", f"out={out}"
        )
        assert rc == 0, err
        assert "checked:" in stdout and "p50" in stdout and "p99" in stdout, stdout
        assert "over 1000 calls" in stdout
        got, ref_selected, info = _load_elsewhere(out, fmt, obs, tmp_path)
        assert "drlr" not in info["modules"] and "torchrl" not in info["modules"], info
        if fmt == "onnx":
            assert "torch" not in info["modules"], info  # onnxruntime and numpy only
        expected, expected_ref = _torch_actions(runs["drlr"], policy, obs)
        assert got.shape == (100, 1) and got.dtype == np.float32
        assert np.abs(got - expected.numpy()).max() <= 1e-5
        assert np.all(np.abs(got) <= 2.0)  # Pendulum's action box
        if policy == "hybrid":
            assert info["names"] == ["action", "ref_selected"]
            np.testing.assert_array_equal(ref_selected, expected_ref.reshape(-1).numpy())
            # the rule is exercised: both policies act on some of these states
            assert 0 < ref_selected.sum() < len(ref_selected), ref_selected.sum()


def test_td3_family_exports_the_deterministic_actor_and_ibrl_rule(runs, tmp_path, capsys):
    obs = _fresh_observations()
    for policy in ("rl", "hybrid"):
        out = tmp_path / f"ibrl-{policy}.pt"
        rc, stdout, err = _export(
            capsys,
            f"checkpoint={runs['ibrl']}",
            "format=torchscript",
            f"policy={policy}",
            f"out={out}",
        )
        assert rc == 0, err
        got, ref_selected, _ = _load_elsewhere(out, "torchscript", obs, tmp_path)
        expected, expected_ref = _torch_actions(runs["ibrl"], policy, obs)
        assert np.abs(got - expected.numpy()).max() <= 1e-5
        if policy == "hybrid":
            assert "Q'(s, mu(s)) > Q'(s, pi(s))" in stdout
            np.testing.assert_array_equal(ref_selected, expected_ref.reshape(-1).numpy())


def _one_line(rc: int, err: str, *needles: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, lines
    assert all(n in lines[0] for n in needles), lines[0]


def test_bad_input_fails_with_one_line(runs, tmp_path, capsys):
    out = tmp_path / "policy.onnx"
    ckpt = f"checkpoint={runs['drlr']}"
    _one_line(*_export(capsys, ckpt, "format=tflite", f"out={out}")[::2], "format='tflite'")
    _one_line(*_export(capsys, ckpt, f"out={out}")[::2], "format=<onnx|torchscript>")
    _one_line(*_export(capsys, ckpt, "format=torchscript")[::2], "out=<file>")
    _one_line(*_export(capsys, ckpt, "format=torchscript", "policy=mu", f"out={out}")[::2], "mu")
    missing = f"checkpoint={tmp_path / 'nope'}"
    _one_line(*_export(capsys, missing, "format=torchscript", f"out={out}")[::2], "no checkpoint")
    rc, _, err = _export(
        capsys, f"checkpoint={runs['sac']}", "format=torchscript", "policy=hybrid", f"out={out}"
    )
    _one_line(rc, err, "policy=hybrid is not available for algo=sac")
    # a corrupt checkpoint is refused by the safe loader (docs/security.md), nothing is written
    bad = tmp_path / "bad"
    (bad / "checkpoints" / "ckpt-0000000200").mkdir(parents=True)
    (bad / "checkpoints" / "latest").write_text("ckpt-0000000200")
    (bad / "checkpoints" / "ckpt-0000000200" / "state.pt").write_bytes(b"not a checkpoint")
    rc, _, err = _export(capsys, f"checkpoint={bad}", "format=torchscript", f"out={out}")
    _one_line(rc, err, "state.pt", "cannot read the checkpoint state")
    assert not out.exists() and not list(tmp_path.glob(".policy.onnx.*"))


def test_the_exported_file_follows_the_umask(runs, tmp_path, capsys):
    """The file is written through a temporary file (0600); it ends readable as the umask says
    (0644 under 022), so a controller running as another user can load it."""
    out = tmp_path / "policy.pt"
    old = os.umask(0o022)
    try:
        rc, _, err = _export(
            capsys, f"checkpoint={runs['sac']}", "format=torchscript", f"out={out}"
        )
    finally:
        os.umask(old)
    assert rc == 0, err
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["policy.pt"]
    rc, _, err = _export(
        capsys, f"checkpoint={runs['sac']}", "format=torchscript", f"out={tmp_path}"
    )
    _one_line(rc, err, f"out={tmp_path} is a folder", "policy.pt")


# A task with a Dict observation (tests/gym_test_tasks.py: goal (2), position (2), speed (1), all
# float64): the file takes the entries by name as gymnasium gives them; the loader below never
# imports drlr, only gymnasium, the task's module and onnxruntime.
DICT_LOADER = r"""
import json, sys
import gymnasium as gym
import numpy as np
import onnxruntime as ort
import gym_test_tasks
path, out_file = sys.argv[1:3]
env = gym.make(gym_test_tasks.ID, goal=[0.5, -0.5])
obs, _ = env.reset(seed=5)
rows = []
for _ in range(30):
    rows.append(obs)
    obs, *_ = env.step(env.action_space.sample())
feed = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
inputs = [(i.name, i.type) for i in session.get_inputs()]
action = session.run(["action"], feed)[0]
np.savez(out_file, action=action, **feed)
print(json.dumps({"inputs": inputs, "modules": [m for m in ("drlr", "torch") if m in sys.modules]}))
"""


def test_dict_observation_is_flattened_inside_the_file(tmp_path, capsys):
    pytest.importorskip("onnxruntime", reason="pip install 'drlr[export]'")
    import gym_test_tasks

    from drlr.data.obs_layout import flatten_arrays

    run = tmp_path / "point"
    task = ["env=gym", "env.imports=[gym_test_tasks]", f"env.id={gym_test_tasks.ID}"]
    cfg = compose([*task, "+env.kwargs.goal=[0.5,-0.5]", *BASE, "algo=sac", f"run_dir={run}"])
    assert TrainingRun(cfg).train()["frames"] == 200
    out = tmp_path / "point.onnx"
    # the run's config imports a module: opening it needs allow_code=true (docs/security.md)
    rc, _, err = _export(capsys, f"checkpoint={run}", "format=onnx", f"out={out}")
    _one_line(rc, err, "env.imports=[gym_test_tasks]", "allow_code=true")
    rc, stdout, err = _export(
        capsys, f"checkpoint={run}", "format=onnx", f"out={out}", "allow_code=true"
    )
    assert rc == 0, err
    assert (
        "goal [batch, 2] float64, position [batch, 2] float64, speed [batch, 1] float64" in stdout
    )
    env = {"PYTHONPATH": str(Path(__file__).parent), "PATH": "/usr/bin:/bin"}
    res = subprocess.run(
        [sys.executable, "-c", DICT_LOADER, str(out), str(tmp_path / "got.npz")],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    info = json.loads(res.stdout.strip().splitlines()[-1])
    assert info["modules"] == [] and [n for n, _ in info["inputs"]] == ["goal", "position", "speed"]
    got = np.load(tmp_path / "got.npz")
    layout = [("goal", 2), ("position", 2), ("speed", 1)]
    flat = torch.from_numpy(flatten_arrays({k: got[k] for k, _ in layout}, layout, batch_dims=1))
    expected, _ = _torch_actions(run, "rl", flat, allow_code=True)
    assert np.abs(got["action"] - expected.numpy()).max() <= 1e-5


def test_drlr_eval_runs_the_reference_alone_on_the_same_initial_states(runs):
    from omegaconf import OmegaConf

    from drlr.config.compose import plain
    from drlr.reference.policy import load_reference
    from drlr.run.evaluation import evaluate_policies
    from drlr.run.inference import evaluate_checkpoint

    metrics, _ = evaluate_checkpoint(str(runs["drlr"]), 2, seed=7)
    assert {"rl/return", "hybrid/return", "reference/return"} <= set(metrics)
    alone, _ = evaluate_checkpoint(str(runs["drlr"]), 2, policy="reference", seed=7)
    assert alone["reference/return"] == metrics["reference/return"]  # same states, deterministic
    env_cfg = plain(OmegaConf.load(runs["drlr"] / "config.yaml").env)
    env = make_env(env_cfg, seed=7)
    mu = load_reference(runs["drlr"] / "reference.pt", 3, env.action_spec_unbatched)
    want, _ = evaluate_policies({"mu": mu}, env, 2, seed=7)["mu"]
    assert alone["reference/return"] == pytest.approx(want["return"], rel=1e-6)
    assert "reference/return" not in evaluate_checkpoint(str(runs["sac"]), 1)[0]  # no mu: none
