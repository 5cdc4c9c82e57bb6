"""The bad-input battery: every bad input ends with exit status 2, one line on stderr, no traceback,
and no file already on disk changed (README, "What bad input does"; issue 11).

Each case runs ``drlr.cli.main`` in-process on inputs built once per module (a tiny trained
Pendulum run, good and broken demo files in both formats, reference files), hashes every file
under the case's folder and the shared inputs before and after, and checks the one line names
the problem. Fail-fast cases never train: the whole battery takes seconds per case.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from conftest import FAST

from drlr.cli import main
from drlr.config import compose
from drlr.data import load_demos, write_minari
from drlr.envs import make_env
from drlr.run.training import train

TINY = [
    *FAST,
    "algo.actor_net.hidden=[16,16]",
    "algo.critic_net.hidden=[16,16]",
    "algo.batch_size=16",
    "env=pendulum",
    "logger=csv",
]
SAC = [*TINY, "algo=sac"]
DEMO_RUN = [*SAC, "algo.demo_batch_size=8"]  # loads (and checks) demos.path before anything else
N = 60  # demo rows: 3 episodes of 20 steps


# ------------------------------------------------------------------------------------ inputs


def _episodes():
    env = make_env({"name": "Pendulum-v1", "max_episode_steps": 20}, seed=3)
    torch.manual_seed(0)
    rollout = env.rollout(N, break_when_any_done=False)
    low, high = env.action_spec_unbatched.space.low, env.action_spec_unbatched.space.high
    env.close()
    return [rollout[i * 20 : (i + 1) * 20] for i in range(3)], low, high


def _npz_arrays(episodes) -> dict[str, np.ndarray]:
    cat = torch.cat(episodes, 0)
    return {
        "observations": cat["observation"].numpy(),
        "actions": cat["action"].numpy(),
        "rewards": cat["next", "reward"].reshape(-1).numpy(),
        "next_observations": cat["next", "observation"].numpy(),
        "terminations": cat["next", "terminated"].reshape(-1).numpy(),
        "truncations": cat["next", "truncated"].reshape(-1).numpy(),
    }


def _bad_npz(arrays: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    a = arrays
    out_of_box = a["actions"].copy()
    out_of_box[7, 0] = 5.0  # Pendulum's box is [-2, 2]
    inf_reward = a["rewards"].copy()
    inf_reward[11] = np.inf
    flags = a["terminations"].astype(np.int64)
    flags[4] = 2
    return {
        "actions_out_of_box": {**a, "actions": out_of_box},
        "next_obs_rows": {**a, "next_observations": a["next_observations"][:-3]},
        "string_rewards": {**a, "rewards": np.array(["bad"] * N)},
        "inf_reward": {**a, "rewards": inf_reward},
        "flag_two": {**a, "terminations": flags},
        "reward_columns": {**a, "rewards": np.stack([a["rewards"]] * 2, 1)},
        "obs_dim": {**a, "observations": np.zeros((N, 4), np.float32)},
        "no_actions": {k: v for k, v in a.items() if k != "actions"},
        "action_rows": {**a, "actions": a["actions"][:-1]},
        "zero_rows": {k: v[:0] for k, v in a.items()},
    }


def _edit_minari(path: Path, episode: int, field: str, value: np.ndarray) -> None:
    with h5py.File(path / "data" / "main_data.hdf5", "r+") as f:
        group = f[f"episode_{episode}"]
        del group[field]
        group.create_dataset(field, data=value)


def _bad_minari(root: Path, episodes, low, high) -> dict[str, Path]:
    out = {}
    for name in ("mx_out_of_box", "mx_mid_episode_end", "mx_reward_rows", "mx_flag_three"):
        out[name] = write_minari(root / name, episodes, "test/pendulum-v0", low, high)
    actions = episodes[1]["action"].numpy().copy()
    actions[5, 0] = -9.0
    _edit_minari(out["mx_out_of_box"], 1, "actions", actions)
    ends = np.zeros(20, bool)
    ends[[6, 19]] = True
    _edit_minari(out["mx_mid_episode_end"], 2, "truncations", ends)
    _edit_minari(out["mx_reward_rows"], 0, "rewards", np.zeros(19))
    flags = np.zeros(20, np.int64)
    flags[3] = 3
    _edit_minari(out["mx_flag_three"], 0, "terminations", flags)
    return out


@dataclass
class World:
    root: Path
    run: Path  # a trained run with checkpoints at 100 and 200 frames
    paths: dict[str, Path]

    def path(self, name: str) -> Path:
        return self.paths[name]


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> World:
    root = tmp_path_factory.mktemp("bad_inputs")
    episodes, low, high = _episodes()
    arrays = _npz_arrays(episodes)
    paths = {"good_npz": root / "good.npz"}
    np.savez(paths["good_npz"], **arrays)
    for name, fields in _bad_npz(arrays).items():
        paths[name] = root / f"{name}.npz"
        np.savez(paths[name], **fields)
    paths["junk_npz"] = root / "junk.npz"
    paths["junk_npz"].write_bytes(b"not a zip file at all")
    paths["empty_npz"] = root / "empty.npz"
    paths["empty_npz"].write_bytes(b"")
    paths["good_minari"] = write_minari(root / "good_minari", episodes, "test/p-v0", low, high)
    paths.update(_bad_minari(root, episodes, low, high))
    paths["text_ref"] = root / "ref.pt"
    paths["text_ref"].write_text("this is no reference policy\n")
    paths["dict_ref"] = root / "dict_ref.pt"
    torch.save({"weights": torch.zeros(3)}, paths["dict_ref"])
    paths["a_file"] = root / "a_file.txt"
    paths["a_file"].write_text("a file where a run dir is expected\n")
    run = root / "run"
    train(
        compose(
            [
                *SAC,
                "total_frames=200",
                "init_random_frames=100",
                "collector.frames_per_batch=50",
                "algo.utd=0.1",
                "eval.interval=0",
                "checkpoint.interval=100",
                "reference.eval_episodes=0",
                f"run_dir={run}",
            ]
        )
    )
    assert (run / "checkpoints" / "latest").read_text() == "ckpt-0000000200"
    return World(root, run, paths)


# ----------------------------------------------------------------------------------- checking


def _hashes(*roots: Path) -> dict[str, str]:
    out = {}
    for root in roots:
        for p in sorted(root.rglob("*")) if root.is_dir() else [root]:
            if p.is_file():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _unwritable(case_dir: Path) -> Path:
    """A folder this process cannot create files in (a read-only one; /sys for root)."""
    if os.geteuid() == 0:
        return Path("/sys")
    folder = case_dir / "read_only"
    folder.mkdir()
    folder.chmod(0o555)
    return folder


def _copy_run(world: World, case_dir: Path) -> Path:
    run = case_dir / "run"
    shutil.copytree(world.run, run)
    return run


def _stale_run(case_dir: Path) -> Path:
    run = case_dir / "stale"
    run.mkdir()
    (run / "config.yaml").write_text("seed: 0\n")
    (run / "metrics").mkdir()
    (run / "metrics" / "log.csv").write_text("1,2\n")
    return run


Build = Callable[[World, Path], list[str]]


def _c(name: str, build: Build, *needles: str) -> pytest.param:
    return pytest.param(build, needles, id=name)


def _train(*extra: str) -> Build:
    return lambda w, d: ["train", *SAC, *extra]


def _demos(name: str) -> Build:
    return lambda w, d: ["train", *DEMO_RUN, f"demos.path={w.path(name)}", f"run_dir={d / 'r'}"]


def _resume(edit: Callable[[Path], None], *extra: str) -> Build:
    def build(w: World, d: Path) -> list[str]:
        run = _copy_run(w, d)
        edit(run)
        return ["train", f"resume={run}", "total_frames=400", *extra]

    return build


def _eval(edit: Callable[[Path], None], *extra: str) -> Build:
    def build(w: World, d: Path) -> list[str]:
        run = _copy_run(w, d)
        edit(run)
        return ["eval", f"checkpoint={run}", "episodes=1", *extra]

    return build


def _reference(name: str) -> Build:
    def build(w: World, d: Path) -> list[str]:
        ref = w.path(name) if name in w.paths else d / "missing.pt"
        return [
            "train",
            *TINY,
            "algo=drlr",
            f"demos.path={w.path('good_npz')}",
            f"reference.checkpoint={ref}",
            f"run_dir={d / 'r'}",
        ]

    return build


def _nothing(run: Path) -> None:
    return None


NOT_YAML = "cells: [unclosed\n  - : :\n"  # a YAML parser error


def _text(rel: str, text: str) -> Callable[[Path], None]:
    """Write ``text`` to ``rel`` under a folder (a run's config.yaml, a dataset's metadata)."""

    def edit(folder: Path) -> None:
        (folder / rel).write_text(text)

    return edit


def _minari_meta(text: str) -> Build:
    """Train on a copy of the good Minari dataset whose metadata.json holds ``text``."""

    def build(w: World, d: Path) -> list[str]:
        data = d / "mx"
        shutil.copytree(w.path("good_minari"), data)
        next(data.rglob("metadata.json")).write_text(text)
        return ["train", *DEMO_RUN, f"demos.path={data}", f"run_dir={d / 'r'}"]

    return build


def _sweep_dir(text: str) -> Callable[[World, Path], Path]:
    def make(w: World, d: Path) -> Path:
        sweep = d / "sweep"
        sweep.mkdir()
        (sweep / "sweep.yaml").write_text(text)
        return sweep

    return make


def _results(name: str, text: str) -> Callable[[World, Path], Path]:
    """A results folder (as ``drlr report export=true`` writes it): one run and ``name``
    (``labels.yaml`` inside the run, ``pending.yaml`` beside it) holding ``text``."""

    def make(w: World, d: Path) -> Path:
        folder, run = d / "results", d / "results" / "run"
        shutil.copytree(w.run / "metrics", run / "metrics")
        shutil.copy2(w.run / "config.yaml", run / "config.yaml")
        (run / "labels.yaml").write_text("task: Pendulum-v1\nmethod: sac\nseed: 0\n")
        (run / name if name == "labels.yaml" else folder / name).write_text(text)
        return folder

    return make


def _report(folder: Callable[[World, Path], Path]) -> Build:
    return lambda w, d: ["report", str(folder(w, d)), f"out={d / 'report'}"]


def _sweep(text: str) -> Build:
    return lambda w, d: ["train", "-m", *SAC, "seed=1,2", f"sweep.dir={_sweep_dir(text)(w, d)}"]


def _ckpts(run: Path) -> list[Path]:
    return sorted((run / "checkpoints").glob("ckpt-*"))


def _write(rel: str, data: bytes) -> Callable[[Path], None]:
    """Overwrite ``rel`` in every checkpoint (resume would fall back to an intact older one)."""

    def edit(run: Path) -> None:
        for ckpt in _ckpts(run):
            (ckpt / rel).write_bytes(data)

    return edit


def _remove(rel: str) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        for ckpt in _ckpts(run):
            shutil.rmtree(ckpt / rel) if (ckpt / rel).is_dir() else (ckpt / rel).unlink()

    return edit


def _garbage_latest(run: Path) -> None:
    (run / "checkpoints" / "latest").write_text("../../etc")
    _write("state.pt", b"garbage")(run)


CASES = [
    # --- config values: types, ranges, choices (refused at composition, nothing built)
    _c("total_frames_abc", _train("total_frames=abc"), "total_frames='abc'", "integer >= 1"),
    _c("total_frames_zero", _train("total_frames=0"), "total_frames=0"),
    _c("batch_size_negative", _train("algo.batch_size=-1"), "algo.batch_size=-1"),
    _c("capacity_negative", _train("replay.capacity=-5"), "replay.capacity=-5", "or null"),
    _c(
        "prefill_not_a_count",
        _train("demos.prefill_replay=most"),
        "demos.prefill_replay='most'",
        "all (every demo transition) or an integer >= 0",
    ),
    _c("critic_lr_negative", _train("algo.critic_lr=-1"), "algo.critic_lr=-1", "> 0"),
    _c("utd_negative", _train("algo.utd=-1"), "algo.utd=-1"),
    _c("keep_zero", _train("checkpoint.keep=0"), "checkpoint.keep=0", ">= 1"),
    _c("frames_per_batch_one", _train("collector.frames_per_batch=1"), "frames_per_batch=1"),
    _c("workers_zero", _train("collector=multisync", "collector.num_workers=0"), "num_workers=0"),
    _c(
        "ray_connect_timeout",
        _train("collector=ray", "collector.connect_timeout=0"),
        "connect_timeout=0",
    ),
    _c("beta_above_one", _train("replay.beta=1.5"), "replay.beta=1.5", "[0, 1]"),
    _c("alpha_negative", _train("replay.alpha=-0.1"), "replay.alpha=-0.1"),
    _c("storage_choice", _train("replay.storage=disk"), "replay.storage='disk'", "memmap"),
    _c("gamma_zero", _train("algo.gamma=0"), "algo.gamma=0", "(0, 1]"),
    _c("tau_two", _train("algo.tau=2"), "algo.tau=2"),
    _c("grad_clip_zero", _train("algo.grad_clip=0"), "algo.grad_clip=0", "or null"),
    _c("demo_batch_negative", _train("algo.demo_batch_size=-1"), "algo.demo_batch_size=-1"),
    _c("rule_choice", lambda w, d: ["train", *TINY, "algo.rule=best"], "algo.rule='best'", "ibrl"),
    _c("seed_negative", _train("seed=-3"), "seed=-3"),
    _c("threads_zero", _train("threads=0"), "threads=0"),
    _c("log_interval_zero", _train("log_interval=0"), "log_interval=0"),
    _c("eval_episodes_zero", _train("eval.episodes=0"), "eval.episodes=0"),
    _c("eval_video_word", _train("eval.video=maybe"), "eval.video='maybe'", "true or false"),
    _c("ref_lr_negative", _train("ref.lr=-1"), "ref.lr=-1"),
    _c("activation_unknown", _train("algo.actor_net.activation=Swish2"), "torch.nn class"),
    _c("hidden_zero", _train("algo.critic_net.hidden=[0]"), "algo.critic_net.hidden=[0]"),
    _c("backend_unknown", _train("logger.backends=[csv,mlflow]"), "logger.backends"),
    _c("clip_actions_word", _train("demos.clip_actions=sure"), "demos.clip_actions='sure'"),
    _c(
        "several_errors_one_line",
        _train("algo.batch_size=0", "algo.utd=0", "replay.capacity=0"),
        "algo.utd=0",
        "(2 more: algo.batch_size, replay.capacity)",
    ),
    # --- cross-key rules
    _c(
        "demos_in_critic_without_demo_rows",
        lambda w, d: (
            ["train", *TINY, "algo=rlpd", "algo.demos_in_critic=true"] + ["algo.demo_batch_size=0"]
        ),
        "demos_in_critic",
        "demo_batch_size > 0",
    ),
    _c(
        "selection_without_reference",
        lambda w, d: ["train", *TINY, "algo=drlr", "algo.uses_reference=false"],
        "algo.rule=drlr",
        "uses_reference=true",
    ),
    _c(
        "fewer_frames_than_workers",
        _train("collector=multisync", "collector.num_workers=3", "collector.frames_per_batch=2"),
        "frames_per_batch=2",
        "num_workers=3",
    ),
    # --- other commands' options
    _c("eval_episodes_abc", _eval(_nothing, "episodes=abc"), "episodes='abc'"),
    _c("eval_episodes_zero", _eval(_nothing, "episodes=0"), "episodes=0"),
    _c(
        "demos_record_n_abc",
        lambda w, d: ["demos", "record", "env=pendulum", "n=abc", f"out={d / 'o'}"],
        "n='abc'",
    ),
    _c(
        "demos_record_quality_on_the_bucket",
        lambda w, d: ["demos", "record", "env=bucket_loading", "quality=mixed50", f"out={d / 'o'}"],
        "has no option quality",
        "is the open drawer's",
    ),
    _c(
        "expert_episodes_negative", lambda w, d: ["expert", "env=mountain_car", "episodes=-1"], "-1"
    ),
    _c(
        "ref_train_seed_word",
        lambda w, d: ["ref", "train", "env=pendulum", f"demos={w.path('good_npz')}", "seed=x"],
        "seed='x'",
    ),
    # --- run dirs
    _c(
        "run_dir_is_a_file",
        lambda w, d: ["train", *SAC, f"run_dir={w.path('a_file')}"],
        "is a file, not a folder",
    ),
    _c(
        "run_dir_under_a_file",
        lambda w, d: ["train", *SAC, f"run_dir={w.path('a_file')}/run"],
        "is a file, not a folder",
    ),
    _c(
        "run_dir_not_writable",
        lambda w, d: ["train", *SAC, f"run_dir={_unwritable(d)}/run"],
        "choose a writable run_dir",
    ),
    _c(
        "run_dir_of_a_run_stopped_before_a_checkpoint",
        lambda w, d: ["train", *SAC, f"run_dir={_stale_run(d)}"],
        "no checkpoint",
        "delete it or choose another run_dir",
    ),
    _c(
        "run_dir_holding_a_run",
        lambda w, d: ["train", *SAC, f"run_dir={_copy_run(w, d)}"],
        "already holds a run",
        "resume=",
    ),
    _c(
        "resume_of_a_folder_without_config",
        lambda w, d: ["train", f"resume={d}", "total_frames=400"],
        "no config.yaml",
    ),
    _c("resume_total_frames_abc", _resume(_nothing, "total_frames=abc"), "total_frames='abc'"),
    _c("resume_batch_size_zero", _resume(_nothing, "algo.batch_size=0"), "algo.batch_size=0"),
    _c(
        "resume_config_not_yaml",
        _resume(_text("config.yaml", NOT_YAML)),
        "config.yaml: not readable as YAML",
        "restore it",
    ),
    _c("resume_config_empty", _resume(_text("config.yaml", "")), "config.yaml", "an empty file"),
    _c("resume_config_text", _resume(_text("config.yaml", "a run\n")), "expected a mapping"),
    # --- demo files (.npz)
    _c("npz_action_out_of_box", _demos("actions_out_of_box"), "row 7", "5", "demos.clip_actions"),
    _c("npz_next_obs_rows", _demos("next_obs_rows"), "'next_observations' has 57 rows"),
    _c(
        "prefill_all_exceeds_capacity",
        lambda w, d: [*_demos("good_npz")(w, d), "demos.prefill_replay=all", "replay.capacity=20"],
        "exceeds the replay capacity 20",
        "demos.prefill_replay to at most 20",
    ),
    _c("npz_string_rewards", _demos("string_rewards"), "'rewards' holds", "expected numbers"),
    _c("npz_inf_reward", _demos("inf_reward"), "NaN or inf", "row 11"),
    _c("npz_flag_two", _demos("flag_two"), "'terminations' must hold 0/1", "row 4"),
    _c("npz_reward_columns", _demos("reward_columns"), "'rewards' has shape (60, 2)"),
    _c("npz_obs_dim", _demos("obs_dim"), "'observation' has shape (60, 4)", "(N, 3)"),
    _c("npz_no_actions", _demos("no_actions"), "'actions' is missing"),
    _c("npz_action_rows", _demos("action_rows"), "'actions' has 59 rows"),
    _c("npz_junk", _demos("junk_npz"), "cannot read the .npz file"),
    _c("npz_zero_rows", _demos("zero_rows"), "'observations' has no rows", "drlr demos record"),
    _c("npz_empty_file", _demos("empty_npz"), "cannot read the .npz file"),
    _c(
        "demos_path_missing",
        lambda w, d: ["train", *DEMO_RUN, f"demos.path={d / 'none.npz'}"],
        "no such demo dataset",
    ),
    _c(
        "ref_train_action_out_of_box",
        lambda w, d: (
            ["ref", "train", "env=pendulum", f"demos={w.path('actions_out_of_box')}"]
            + [f"out={d / 'ref.pt'}"]
        ),
        "outside the env's action box",
        "clip_actions=true",
    ),
    # --- demo files (Minari)
    _c("minari_action_out_of_box", _demos("mx_out_of_box"), "episode 1, step 5", "-9"),
    _c("minari_mid_episode_end", _demos("mx_mid_episode_end"), "episode 2", "at step 6"),
    _c("minari_reward_rows", _demos("mx_reward_rows"), "episode 0 field 'rewards' has shape"),
    _c("minari_flag_three", _demos("mx_flag_three"), "must hold 0/1", "step 3"),
    _c("minari_metadata_not_json", _minari_meta("{not json"), "metadata.json", "re-record"),
    _c("minari_metadata_a_list", _minari_meta("[1, 2]"), "metadata.json", "expected an object"),
    # --- output files
    _c(
        "ref_train_out_is_a_folder",
        lambda w, d: ["ref", "train", "env=pendulum", f"demos={w.path('good_npz')}", f"out={d}"],
        "is a folder",
        "reference.pt",
    ),
    # --- the YAML files of sweeps and reports
    _c("report_sweep_yaml_empty", _report(_sweep_dir("")), "sweep.yaml", "an empty file"),
    _c("report_sweep_yaml_not_yaml", _report(_sweep_dir(NOT_YAML)), "sweep.yaml", "not readable"),
    _c("report_sweep_yaml_no_cells", _report(_sweep_dir("common: []\n")), "'cells'"),
    _c("sweep_sweep_yaml_empty", _sweep(""), "sweep.yaml", "an empty file", "sweep.dir"),
    _c("sweep_sweep_yaml_not_yaml", _sweep(NOT_YAML), "sweep.yaml", "not readable as YAML"),
    _c("report_labels_not_yaml", _report(_results("labels.yaml", NOT_YAML)), "labels.yaml"),
    _c("report_labels_empty", _report(_results("labels.yaml", "")), "labels.yaml", "empty"),
    _c("report_pending_not_yaml", _report(_results("pending.yaml", NOT_YAML)), "pending.yaml"),
    _c("report_pending_text", _report(_results("pending.yaml", "x\n")), "a list of pending"),
    _c("report_pending_rows", _report(_results("pending.yaml", "[1]\n")), "not a pending cell"),
    # --- checkpoints
    _c("eval_no_checkpoint", lambda w, d: ["eval", f"checkpoint={d}"], "no checkpoint found"),
    _c(
        "latest_names_garbage",
        _eval(_garbage_latest),
        "not a checkpoint folder",
    ),
    _c("state_truncated", _eval(_write("state.pt", b"PK\x03\x04")), "state.pt"),
    _c(
        "resume_state_garbage",
        _resume(_write("state.pt", b"garbage")),
        "state.pt",
    ),
    _c(
        "resume_replay_meta_truncated",
        _resume(_write("replay/replay_meta.pt", b"PK\x03\x04trunc")),
        "replay_meta.pt",
    ),
    _c(
        "resume_replay_rows_missing",
        _resume(_remove("replay/rows")),
        "replay",
    ),
    # --- reference files
    _c("reference_missing", _reference("missing"), "not found"),
    _c("reference_text_file", _reference("text_ref"), "ref.pt"),
    _c("reference_not_a_policy", _reference("dict_ref"), "not a drlr reference checkpoint"),
]


@pytest.mark.parametrize("build, needles", CASES)
def test_bad_input_is_one_line_exit_2_and_touches_nothing(
    world, tmp_path, capsys, monkeypatch, build, needles
):
    monkeypatch.chdir(tmp_path)  # a run given no run_dir would land here (runs/)
    args = build(world, tmp_path)
    before = _hashes(world.root, tmp_path)
    entries = {p for p in tmp_path.rglob("*")}
    capsys.readouterr()
    rc = main(args)
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1, (rc, err)
    assert "Traceback" not in err[0] and err[0].startswith(f"drlr {args[0]}: error: "), err
    assert all(n in err[0] for n in needles), (needles, err[0])
    assert _hashes(world.root, tmp_path) == before
    assert {p for p in tmp_path.rglob("*")} == entries  # no run dir (or anything) left behind


def test_the_battery_has_at_least_40_cases():
    assert len(CASES) >= 40


def test_schema_choices_match_the_code_that_reads_them():
    from drlr.collectors.factory import COLLECTOR_KINDS
    from drlr.config import schema as s
    from drlr.config.schema import LOGGER_BACKENDS as BACKENDS
    from drlr.data import REPLAY_STORAGES
    from drlr.reference.policy import KINDS
    from drlr.selection import METRICS, rule_names

    def accepted(model, key, values):
        return [v for v in values if not s.config_errors({key: v}, model)]

    assert accepted(s.CollectorConfig, "kind", COLLECTOR_KINDS) == list(COLLECTOR_KINDS)
    assert accepted(s.ReplayConfig, "storage", REPLAY_STORAGES) == list(REPLAY_STORAGES)
    assert accepted(s.AlgoConfig, "rule", rule_names()) == list(rule_names())
    assert accepted(s.AlgoConfig, "metric", METRICS) == list(METRICS)
    assert accepted(s.RefConfig, "kind", KINDS) == list(KINDS)
    assert not s.config_errors({"backends": list(BACKENDS)}, s.LoggerConfig)
    for algo in ("drlr", "drlr_qfilter", "drlr_td3", "ibrl", "ibrl_sac", "rlpd", "sac", "td3"):
        compose([f"algo={algo}"])  # every shipped config passes its own schema
    for env in ("bucket_loading", "open_drawer", "open_drawer_sparse", "mountain_car", "gym"):
        compose([f"env={env}", "ref=td3bc", "collector=multisync", "logger=tensorboard"])


def test_clip_actions_clips_into_the_box_and_leaves_good_rows_alone(world):
    env = make_env({"name": "Pendulum-v1"})
    spec = env.action_spec_unbatched
    env.close()
    good = load_demos(world.path("good_npz"), (3,), spec)
    clipped = load_demos(world.path("actions_out_of_box"), (3,), spec, clip_actions=True)
    assert float(clipped["action"][7, 0]) == 2.0
    others = torch.ones(N, dtype=torch.bool)
    others[7] = False
    assert torch.equal(clipped["action"][others], good["action"][others])
    assert compose(["demos.clip_actions=true"]).demos.clip_actions is True


def test_a_python_run_that_cannot_be_built_leaves_no_run_dir(world, tmp_path):
    """TrainingRun from Python: a build refused after the run dir was made removes it again, so
    the same run_dir works once the input is fixed (the CLI did this; the API left a husk)."""
    from drlr import DrlrError
    from drlr.run.training import TrainingRun

    run_dir = tmp_path / "r"
    base = [*TINY, "algo=drlr", f"demos.path={world.path('good_npz')}", f"run_dir={run_dir}"]
    with pytest.raises(DrlrError, match="ref.pt"):
        TrainingRun(compose([*base, f"reference.checkpoint={world.path('text_ref')}"]))
    assert not run_dir.exists()
    run = TrainingRun(compose([*base, "ref.steps=5", "reference.eval_episodes=0"]))
    assert (run_dir / "reference.pt").exists()
    run.collector.shutdown()
