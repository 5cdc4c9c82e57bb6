"""Opening a checkpoint or a run never executes code from it (docs/security.md).

One tiny DRLR run on Pendulum (its own reference policy, replay checkpoint) is trained once; each
test copies it, plants a crafted file that creates a marker file when unpickled, and checks that
``drlr eval`` and ``drlr train resume=`` refuse it with one line and exit 2, that the marker was
never created and that nothing in the run changed.
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import random
import shutil
import stat

import numpy as np
import pytest
import torch
from conftest import FAST, run_cli
from omegaconf import OmegaConf
from pendulum_demos import write_pendulum_demos

from drlr import DrlrError
from drlr.cli import main
from drlr.config import compose
from drlr.data import TRANSITION_KEYS, write_minari
from drlr.envs import make_env
from drlr.files.safe_io import code_entries
from drlr.run.checkpoint import write_manifest
from drlr.run.training import TrainingRun, train

TRAIN = [
    *FAST,
    "env=pendulum",
    "algo=drlr",
    "logger=csv",
    "collector.frames_per_batch=100",
    "init_random_frames=100",
    "algo.demo_batch_size=8",
    "algo.compare_batch_size=8",
    "ref.steps=20",
    "eval.episodes=1",
    "eval.interval=200",
    "checkpoint.interval=200",
    "log_interval=100",
    "replay.alpha=0.6",  # prioritized: the round trip covers the priority trees too
]
CRAFTED = (
    "checkpoints/ckpt-0000000200/state.pt",
    "checkpoints/ckpt-0000000200/replay/replay_meta.pt",
    "reference.pt",
)


class Touch:
    """Unpickling this creates ``marker``: what a malicious file would do with real code."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (self.marker,))


def _tensors(tree, prefix=""):
    """Every tensor of a nested state dict, by path."""
    if isinstance(tree, torch.Tensor):
        return {prefix: tree.detach().clone()}
    if isinstance(tree, dict):
        items = tree.items()
    elif isinstance(tree, list | tuple):
        items = enumerate(tree)
    else:
        return {}
    return {k: v for key, sub in items for k, v in _tensors(sub, f"{prefix}/{key}").items()}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """(run dir, the live tensors at its last checkpoint) of a 200-frame DRLR run."""
    root = tmp_path_factory.mktemp("security")
    demos = write_pendulum_demos(root / "demos.npz")
    run = TrainingRun(
        compose([*TRAIN, f"demos.path={demos}", f"run_dir={root / 'run'}", "total_frames=200"])
    )
    result = run.train()
    assert result["frames"] == 200 and (root / "run" / "reference.pt").exists()
    # one evaluation protocol: the RL policy alone and the selector, both logged
    assert {"eval/rl/return", "eval/hybrid/return", "eval/hybrid/q_return_bias"} <= set(
        result["eval"]
    )
    n = len(run.replay)
    live = {
        "loss": _tensors(run.algorithm.loss.state_dict()),
        "policy": _tensors(run.algorithm.exploration_policy.state_dict()),
        "stepper": _tensors(run.stepper.state_dict()),
        "rows": run.replay.storage.get(torch.arange(n)).select(*TRANSITION_KEYS).clone(),
        "sum": torch.as_tensor(run.replay.sampler._sum_tree[np.arange(n)]),
    }
    return root / "run", live


def _copy(trained, tmp_path) -> pathlib.Path:
    run = tmp_path / "run"
    shutil.copytree(trained[0], run)
    return run


def _plant(obj, path: pathlib.Path) -> None:
    """Write ``obj`` to ``path`` as an attacker would: inside a checkpoint, its manifest is rewritten
    too (the manifest detects damage, not tampering; safe loading must refuse the file)."""
    torch.save(obj, path)
    for folder in path.parents:
        if folder.name.startswith("ckpt-"):
            write_manifest(folder)
            break


def _snapshot(root: pathlib.Path):
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")}


def _one_error_line(capsys, rc, *needles):
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1, err
    assert all(n in err[0] for n in needles), err[0]
    return err[0]


@pytest.mark.parametrize("crafted", CRAFTED)
def test_a_crafted_file_is_refused_and_nothing_of_it_runs(trained, tmp_path, capsys, crafted):
    run, marker = _copy(trained, tmp_path), tmp_path / "MARKER"
    _plant({"format": "drlr-reference-v1", "payload": Touch(marker)}, run / crafted)
    before = _snapshot(run)
    for args in (
        ["eval", f"checkpoint={run}", "episodes=1"],
        ["train", f"resume={run}", "total_frames=300"],
    ):
        rc = main(args)
        line = _one_error_line(capsys, rc, str(run / crafted))
        assert not marker.exists(), (args, line)
        assert _snapshot(run) == before, args
    # The file is truly malicious: opening it the unsafe way runs it.
    torch.load(run / crafted, weights_only=False)
    assert marker.exists()


def test_the_drlr_command_refuses_a_crafted_state(trained, tmp_path):
    run, marker = _copy(trained, tmp_path), tmp_path / "MARKER"
    state = run / CRAFTED[0]
    _plant({"frames": 200, "config": {}, "rng": Touch(marker)}, state)
    res = run_cli("train", f"resume={run}", "total_frames=300", cwd=tmp_path)
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(err) == 1, res.stderr[-2000:]
    assert f"{state}: refused to open the checkpoint state" in err[0] and "getattr" in err[0]
    assert not marker.exists()


def test_a_run_whose_config_names_code_needs_allow_code(trained, tmp_path, capsys):
    run, marker = _copy(trained, tmp_path), tmp_path / "MARKER"
    (tmp_path / "evil_mod.py").write_text(
        f"import pathlib\npathlib.Path({str(marker)!r}).touch()\n"
    )
    state_path = run / CRAFTED[0]
    state = torch.load(state_path, weights_only=True)
    state["config"]["env"]["imports"] = ["evil_mod"]
    _plant(state, state_path)
    cfg = OmegaConf.load(run / "config.yaml")
    cfg.env.name = "evil_mod:Pendulum-v1"
    OmegaConf.save(cfg, run / "config.yaml")
    before = _snapshot(run)
    rc = main(["eval", f"checkpoint={run}", "episodes=1"])
    _one_error_line(capsys, rc, str(state_path), "env.imports=[evil_mod]", "allow_code=true")
    rc = main(["train", f"resume={run}", "total_frames=300"])
    _one_error_line(capsys, rc, str(run / "config.yaml"), "env.name=evil_mod:Pendulum-v1")
    assert not marker.exists() and _snapshot(run) == before


def test_a_minari_dataset_naming_an_env_to_build_is_refused(tmp_path, capsys):
    """Minari builds the env in ``env_spec`` (any ``module:callable``) when spaces are missing."""
    env = make_env({"name": "Pendulum-v1", "max_episode_steps": 20}, seed=3)
    ep = env.rollout(20, break_when_any_done=False)
    space = env.action_spec_unbatched.space
    env.close()
    demos, marker = tmp_path / "demos", tmp_path / "MARKER"
    write_minari(demos, [ep], "drlr/Pendulum-v1/test-v0", space.low, space.high)
    meta_path = demos / "data" / "metadata.json"
    meta = json.loads(meta_path.read_text())
    del meta["observation_space"], meta["action_space"]
    spec = {"id": "X-v0", "entry_point": "os:system", "kwargs": {"command": f"touch {marker}"}}
    meta["env_spec"] = json.dumps({**spec, "additional_wrappers": []})
    meta_path.write_text(json.dumps(meta))
    args = [*TRAIN, f"demos.path={demos}", f"run_dir={tmp_path / 'run'}", "total_frames=200"]
    rc = main(["train", *args])
    _one_error_line(capsys, rc, str(meta_path), "no observation_space")
    assert not marker.exists() and not (tmp_path / "run").exists()


def test_shipped_configs_name_no_code_and_code_entries_are_found():
    for env in ("pendulum", "mountain_car", "bucket_loading", "open_drawer"):
        assert code_entries(OmegaConf.to_container(compose([f"env={env}"]))) == []
    for algo in ("sac", "td3", "drlr", "drlr_td3", "ibrl", "ibrl_sac", "rlpd"):
        assert code_entries(OmegaConf.to_container(compose(["env=pendulum", f"algo={algo}"]))) == []
    cfg = {
        "env": {"name": "pkg.mod:Env-v0", "imports": ["a", "b"], "device": "cuda:0"},
        "expert": "my.experts:Expert",
        "x": [{"_target_": "os.system"}, "http://host:80/x", "12:30", "${seed}"],
        "key": "${oc.env:WANDB_API_KEY}",
    }
    assert code_entries(cfg) == [
        "env.name=pkg.mod:Env-v0",
        "env.imports=[a,b]",
        "expert=my.experts:Expert",
        "x[0]._target_=os.system",
        "key=${oc.env:WANDB_API_KEY}",
    ]


def test_round_trip_train_checkpoint_resume_eval_is_bitwise(trained, tmp_path, capsys):
    run, live = _copy(trained, tmp_path), trained[1]
    saved = torch.load(run / CRAFTED[0], weights_only=True)
    assert torch.serialization.get_unsafe_globals_in_checkpoint(run / CRAFTED[0]) == []
    resumed = TrainingRun(compose([f"resume={run}", "total_frames=300"]), resume=run)
    restored = {
        "loss": _tensors(resumed.algorithm.loss.state_dict()),
        "policy": _tensors(resumed.algorithm.exploration_policy.state_dict()),
        "stepper": _tensors(resumed.stepper.state_dict()),
    }
    for part, tensors in restored.items():
        assert tensors.keys() == live[part].keys() and len(tensors) > 0, part
        for key, value in tensors.items():
            assert torch.equal(value, live[part][key]), (part, key)
    n = live["rows"].shape[0]
    rows = resumed.replay.storage.get(torch.arange(n)).select(*TRANSITION_KEYS)
    assert len(resumed.replay) == n and (rows == live["rows"]).all()
    assert torch.equal(torch.as_tensor(resumed.replay.sampler._sum_tree[np.arange(n)]), live["sum"])
    # RNG states are restored last in TrainingRun: they equal the checkpoint's exactly.
    assert random.getstate() == saved["rng"]["python"]
    assert np.array_equal(np.random.get_state()[1], saved["rng"]["numpy"][1].numpy())
    assert torch.equal(torch.get_rng_state(), saved["rng"]["torch"])
    assert resumed.train()["frames"] == 300
    assert main(["eval", f"checkpoint={run}", "episodes=1"]) == 0
    assert "checkpoint at 300 frames" in capsys.readouterr().out


def _hashes(root: pathlib.Path) -> dict[str, str]:
    """Every entry under ``root``: files by SHA-256 of their bytes, folders as such."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "/"
        for p in sorted(root.rglob("*"))
    }


def test_a_run_without_its_reference_is_refused_not_given_a_new_one(trained, tmp_path, capsys):
    """eval, export and resume need the reference the agent was trained with: no silent retrain
    written into the run; the line says how to train one and pass it instead."""
    run = _copy(trained, tmp_path)
    kept = tmp_path / "kept_reference.pt"
    (run / "reference.pt").rename(kept)
    before = _hashes(run)
    for args in (
        ["eval", f"checkpoint={run}", "episodes=1"],
        ["export", f"checkpoint={run}", "format=torchscript", f"out={tmp_path / 'p.pt'}"],
        ["train", f"resume={run}", "total_frames=300"],
    ):
        rc = main(args)
        line = _one_error_line(capsys, rc, str(run / "reference.pt"), "is missing")
        assert "drlr ref train env=Pendulum-v1" in line and "reference.checkpoint=" in line, line
        assert _hashes(run) == before, args
    # passing it works and still writes nothing into the run
    assert main(["eval", f"checkpoint={run}", "episodes=1", f"reference.checkpoint={kept}"]) == 0
    assert "hybrid:" in capsys.readouterr().out and _hashes(run) == before


def test_eval_leaves_the_run_byte_identical(trained, tmp_path, capsys):
    """Opening a run never changes it: every file's bytes and the set of entries are the same."""
    run = _copy(trained, tmp_path)
    before = _hashes(run)
    assert main(["eval", f"checkpoint={run}", "episodes=2", "seed=3"]) == 0
    assert "rl:" in capsys.readouterr().out
    assert main(["eval", f"checkpoint={run / 'checkpoints' / 'ckpt-0000000200'}"]) == 0
    assert _hashes(run) == before


def test_the_python_api_refuses_a_resumed_config_naming_code(trained, tmp_path):
    """TrainingRun(resume=...) checks allow_code as the CLI does (docs/security.md)."""
    run, marker = _copy(trained, tmp_path), tmp_path / "MARKER"
    (tmp_path / "evil_mod.py").write_text(
        f"import pathlib\npathlib.Path({str(marker)!r}).touch()\n"
    )
    cfg = OmegaConf.load(run / "config.yaml")
    cfg.env.imports = ["evil_mod"]
    OmegaConf.save(cfg, run / "config.yaml")
    before = _hashes(run)
    composed = compose([f"resume={run}", "total_frames=300"])
    with pytest.raises(DrlrError, match=r"env.imports=\[evil_mod\].*allow_code=true"):
        TrainingRun(composed, resume=run)
    with pytest.raises(DrlrError, match="allow_code=true"):
        train(composed)
    assert not marker.exists() and _hashes(run) == before


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_a_saved_reference_follows_the_umask(trained, tmp_path, umask):
    """reference.pt (in a run, or `drlr ref train out=`) is written through a temporary file, whose
    0600 mode must not stay: it gets 0666 minus the umask, like the run's other files."""
    from drlr.reference.policy import load_reference, save_reference

    env = make_env({"name": "Pendulum-v1"})
    spec = env.action_spec_unbatched
    env.close()
    module = load_reference(trained[0] / "reference.pt", 3, spec)
    old = os.umask(umask)
    try:
        path = save_reference(
            tmp_path / "sub" / "reference.pt", module, {"kind": "bc"}, None, 3, spec
        )
        (tmp_path / "plain.txt").write_text("x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    assert stat.S_IMODE(path.stat().st_mode) == stat.S_IMODE(
        (tmp_path / "plain.txt").stat().st_mode
    )
    assert [p.name for p in path.parent.iterdir()] == ["reference.pt"]  # no temporary file left
