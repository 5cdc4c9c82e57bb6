"""LeRobot datasets as a demo source and a recording format (drlr.data.lerobot_io).

tests/data/lerobot_v3_pendulum/ was written by LeRobot's own writer (tests/data/
make_lerobot_fixture.py); its .npz twin holds the same frames in drlr's flat layout.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import FAST, run_cli

from drlr.cli import main
from drlr.data import load_demos
from drlr.data.lerobot_io import read_lerobot
from drlr.demos import record_demos
from drlr.envs import make_env

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

DATA = Path(__file__).parent / "data"
FIXTURE, FIXTURE_NPZ = DATA / "lerobot_v3_pendulum", DATA / "lerobot_v3_pendulum.npz"
KEYS = [
    "observation",
    "action",
    ("next", "reward"),
    ("next", "observation"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
]
PENDULUM = [*FAST, "env=pendulum", "algo=sac", "algo.demo_batch_size=8", "logger=csv"]


def _spec(env_cfg):
    env = make_env(env_cfg)
    try:
        return env.observation_spec["observation"].shape[-1], env.action_spec_unbatched
    finally:
        env.close()


def _assert_same_rows(a, b):
    assert a.shape == b.shape
    for key in KEYS:
        assert torch.equal(a[key], b[key]), key


def _npz(path: Path, episodes) -> Path:
    """The episodes as an .npz without next_observations (one observation a frame, as LeRobot)."""
    cat = torch.cat(episodes, 0)
    np.savez(
        path,
        observations=cat["observation"].numpy(),
        actions=cat["action"].numpy(),
        rewards=cat["next", "reward"].reshape(-1).numpy(),
        terminations=cat["next", "terminated"].reshape(-1).numpy(),
        truncations=cat["next", "truncated"].reshape(-1).numpy(),
    )
    return path


@pytest.fixture(scope="module")
def bucket(tmp_path_factory):
    """Two bucket-loading expert episodes recorded as a LeRobot dataset, and their .npz twin."""
    root = tmp_path_factory.mktemp("lerobot")
    env_cfg = {"name": "bucket_loading"}
    path, episodes = record_demos(env_cfg, 2, root / "bucket", seed=0, fmt="lerobot")
    return path, _npz(root / "bucket.npz", episodes), episodes


def test_a_dataset_written_by_lerobot_reads_as_its_npz_rows():
    obs_dim, spec = _spec({"name": "Pendulum-v1"})
    lerobot = load_demos(FIXTURE, (obs_dim,), spec)
    _assert_same_rows(lerobot, load_demos(FIXTURE_NPZ, (obs_dim,), spec))
    # episode 0 ends with next.done (terminal, kept with its own observation as the next one);
    # episode 1 stops without it: its last frame has no successor and is dropped
    assert lerobot.shape == (12 + 10 - 1,)
    assert lerobot["next", "terminated"].reshape(-1).nonzero().reshape(-1).tolist() == [11]
    assert torch.equal(lerobot["next", "observation"][11], lerobot["observation"][11])
    assert torch.equal(lerobot["next", "observation"][:11], lerobot["observation"][1:12])
    assert lerobot["episode"].tolist() == [0] * 12 + [1] * 9


def test_recorded_bucket_demos_round_trip_to_the_npz_rows(bucket):
    path, npz, episodes = bucket
    obs_dim, spec = _spec({"name": "bucket_loading"})
    lerobot = load_demos(path, (obs_dim,), spec)
    _assert_same_rows(lerobot, load_demos(npz, (obs_dim,), spec))
    assert lerobot.shape == (sum(ep.shape[0] for ep in episodes),)  # terminal ends: none dropped
    info = json.loads((path / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 2
    assert info["features"]["observation.state"]["shape"] == [obs_dim]
    table = pq.read_table(path / "data" / "chunk-000" / "file-000.parquet")
    assert table.column("next.success").to_pylist()[-1] is True  # the task's success, per frame
    assert json.loads((path / "meta" / "drlr.json").read_text())["seed"] == 0


def test_lerobot_opens_what_drlr_writes(bucket):
    """Where LeRobot's dataset code is installed (lerobot-dataset, tests/data/
    make_lerobot_fixture.py), its LeRobotDataset reads drlr's recording frame for frame."""
    lerobot = pytest.importorskip("ledataset.datasets.lerobot_dataset")
    path, _, episodes = bucket
    ds = lerobot.LeRobotDataset("drlr/bucket", root=path)
    cat = torch.cat(episodes, 0)
    assert len(ds) == cat.shape[0] and ds.num_episodes == 2
    for i in (0, 149, 150, len(ds) - 1):
        frame = ds[i]
        assert torch.equal(frame["observation.state"], cat["observation"][i])
        assert torch.equal(frame["action"], cat["action"][i])
        assert float(frame["next.reward"]) == float(cat["next", "reward"][i])
        assert bool(frame["next.done"]) == bool(cat["next", "done"][i])
    assert int(ds[150]["episode_index"]) == 1 and int(ds[150]["frame_index"]) == 0


def test_a_v2_layout_reads_the_same_rows(tmp_path):
    """LeRobot v2.1: one parquet file an episode, meta/episodes.jsonl and meta/tasks.jsonl."""
    old = tmp_path / "v21"
    table = pq.read_table(FIXTURE / "data" / "chunk-000" / "file-000.parquet")
    (old / "data" / "chunk-000").mkdir(parents=True)
    episodes = table.column("episode_index").to_numpy()
    lines = []
    for e in np.unique(episodes):
        part = table.filter(pa.array(episodes == e))
        pq.write_table(part, old / "data" / "chunk-000" / f"episode_{e:06d}.parquet")
        lines.append(json.dumps({"episode_index": int(e), "tasks": ["swing"], "length": len(part)}))
    (old / "meta").mkdir()
    (old / "meta" / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    (old / "meta" / "tasks.jsonl").write_text('{"task_index": 0, "task": "swing"}\n')
    info = json.loads((FIXTURE / "meta" / "info.json").read_text())
    info.update(codebase_version="v2.1", total_chunks=1, total_videos=0)
    info["data_path"] = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
    (old / "meta" / "info.json").write_text(json.dumps(info))
    _assert_same_rows(read_lerobot(old), read_lerobot(FIXTURE))


def test_drlr_trains_from_a_lerobot_dataset(bucket, tmp_path):
    run = tmp_path / "run"
    res = run_cli(
        "train",
        *FAST,
        "env=bucket_loading",
        "algo=drlr",
        f"demos.path={bucket[0]}",
        "total_frames=300",
        "collector.frames_per_batch=100",
        "ref.steps=20",
        "reference.eval_episodes=0",
        "eval.episodes=1",
        "eval.interval=300",
        "checkpoint.interval=300",
        "logger=csv",
        "log_interval=100",
        f"run_dir={run}",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert "finished at 300 frames" in res.stdout
    assert (run / "checkpoints" / "latest").read_text() == "ckpt-0000000300"
    rows = (run / "metrics" / "scalars" / "loss_qvalue.csv").read_text().splitlines()
    assert rows and all(np.isfinite(float(r.split(",")[1])) for r in rows)


def test_demos_record_writes_lerobot_through_the_cli(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["demos", "record", "env=mountain_car", "n=1", f"out={out}", "format=lerobot"]) == 0
    assert "wrote 1 episodes" in capsys.readouterr().out
    demos = read_lerobot(out)
    assert demos["next", "terminated"].sum() == 1 and (out / "meta" / "stats.json").exists()


# ------------------------------------------------------------------------------------ bad input


def _copy(d: Path) -> Path:
    return Path(shutil.copytree(FIXTURE, d / "ds"))


def _data(edit):
    """A copy of the fixture whose data file is ``edit(table)``."""

    def build(d: Path) -> Path:
        ds = _copy(d)
        f = ds / "data" / "chunk-000" / "file-000.parquet"
        pq.write_table(edit(pq.read_table(f)), f)
        return ds

    return build


def _drop_feature(name: str):
    """A copy of the fixture whose meta/info.json lacks the feature ``name``."""

    def build(d: Path) -> Path:
        ds = _copy(d)
        info = json.loads((ds / "meta" / "info.json").read_text())
        info["features"].pop(name)
        (ds / "meta" / "info.json").write_text(json.dumps(info))
        return ds

    return build


def _no_info(d: Path) -> Path:
    ds = _copy(d)
    (ds / "meta" / "info.json").unlink()
    return ds


def _junk(d: Path) -> Path:
    ds = _copy(d)
    (ds / "data" / "chunk-000" / "file-000.parquet").write_bytes(b"not parquet")
    return ds


def _set(column: str, row: int, value, entry: int | None = None):
    """An edit of the data table: ``column[row]`` (its ``entry`` for a vector) becomes ``value``."""

    def edit(table):
        values = table.column(column).to_pylist()
        if entry is None:
            values[row] = value
        else:
            values[row][entry] = value
        i = table.schema.get_field_index(column)
        return table.set_column(i, column, pa.array(values, type=table.schema.field(i).type))

    return edit


def _drop_frame_5(table):
    return table.take([i for i in range(table.num_rows) if i != 5])


def _c(name: str, dataset, *needles: str, keys: str | None = None):
    """A case: ``dataset(tmp_path)`` is the folder demos.path names; ``keys`` the state keys."""
    return pytest.param(dataset, keys, needles, id=name)


BAD = [
    _c("no_info", _no_info, "no meta/info.json"),
    _c(
        "no_action_column",
        _data(lambda t: t.drop_columns(["action"])),
        "file-000.parquet has no column 'action'",
    ),
    _c("no_action_feature", _drop_feature("action"), "no 'action' feature"),
    _c("no_reward_feature", _drop_feature("next.reward"), "no 'next.reward' feature", "rewards"),
    _c(
        "state_size",
        lambda d: FIXTURE,
        "has 4 values per frame, the env's has 3",
        "demos.lerobot_state_keys",
        keys="[observation.state,action]",
    ),
    _c(
        "unknown_state_key",
        lambda d: FIXTURE,
        "no 'observation.environment_state' feature",
        "observation.state",
        keys="[observation.environment_state]",
    ),
    _c(
        "nan_state",
        _data(_set("observation.state", 15, float("nan"), entry=1)),
        "'observation.state' holds NaN or inf",
        "episode 1, frame 3",
    ),
    _c(
        "done_mid_episode",
        _data(_set("next.done", 4, True)),
        "'next.done' ends episode 0 at frame 4",
        "split it into episodes",
    ),
    _c("frames_missing", _data(_drop_frame_5), "jumps from frame_index 4 to 6"),
    _c(
        "action_out_of_box",
        _data(_set("action", 3, 7.5)),
        "episode 0, step 3",
        "outside the env's action box",
        "demos.clip_actions=true",
    ),
    _c("damaged_parquet", _junk, "cannot read data/chunk-000/file-000.parquet"),
]


@pytest.mark.parametrize("dataset, keys, needles", BAD)
def test_bad_lerobot_input_is_one_line_exit_2(
    tmp_path, capsys, monkeypatch, dataset, keys, needles
):
    monkeypatch.chdir(tmp_path)
    args = [
        f"demos.path={dataset(tmp_path)}",
        *([f"demos.lerobot_state_keys={keys}"] if keys else []),
    ]
    capsys.readouterr()
    rc = main(["train", *PENDULUM, *args, f"run_dir={tmp_path / 'run'}"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1, (rc, err)
    assert err[0].startswith("drlr train: error: ") and "Traceback" not in err[0]
    assert all(n in err[0] for n in needles), (needles, err[0])
    assert not (tmp_path / "run").exists()


def test_demos_record_refuses_an_unknown_format(tmp_path, capsys):
    rc = main(["demos", "record", "env=mountain_car", "n=1", f"out={tmp_path / 'o'}", "format=hdf"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1 and "format='hdf'" in err[0] and "lerobot" in err[0]
    assert not (tmp_path / "o").exists()
