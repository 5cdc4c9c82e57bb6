"""Demo datasets (Minari, npz), validation, prioritized replay and the mixed sampler."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from drlr import DrlrError
from drlr.data import (
    DemoStorage,
    MixedSampler,
    as_transitions,
    fingerprint,
    load_demos,
    load_replay,
    make_online_replay,
    read_minari,
    save_replay,
    write_minari,
)

LOW, HIGH = -2 * torch.ones(1), 2 * torch.ones(1)


def _write(tmp_path, episodes, name="ds"):
    return write_minari(tmp_path / name, episodes, "test/pendulum-v0", LOW, HIGH, {"note": "test"})


def test_minari_round_trip_is_exact(tmp_path, pendulum_episodes):
    path = _write(tmp_path, pendulum_episodes)
    demos = load_demos(path, (3,), (1,))
    ref = torch.cat(pendulum_episodes, 0)
    assert demos.shape == (60,)
    for key in [
        "observation",
        "action",
        ("next", "observation"),
        ("next", "reward"),
        ("next", "terminated"),
        ("next", "truncated"),
    ]:
        assert torch.equal(demos[key], ref[key].to(demos[key].dtype)), key
    # the step counter truncated each episode at 20 steps, nothing terminated (no CSV-bool bug)
    assert demos["next", "truncated"].sum() == 3 and demos["next", "terminated"].sum() == 0
    assert demos["episode"].tolist() == [0] * 20 + [1] * 20 + [2] * 20
    assert demos["is_demo"].all()


def test_fingerprint_is_stable_and_sensitive(tmp_path, pendulum_episodes):
    demos = read_minari(_write(tmp_path, pendulum_episodes))
    assert fingerprint(demos) == fingerprint(demos.clone())
    changed = demos.clone()
    changed["action"][5] += 1e-3
    assert fingerprint(changed) != fingerprint(demos)


def test_wrong_shape_names_file_field_and_expected_shape(tmp_path, pendulum_episodes):
    path = _write(tmp_path, pendulum_episodes)
    with pytest.raises(DrlrError) as err:
        load_demos(path, (4,), (1,))
    msg = str(err.value)
    assert str(path) in msg and "'observation'" in msg and "(N, 4)" in msg and "\n" not in msg


def test_nan_is_rejected_with_row(tmp_path, pendulum_episodes):
    pendulum_episodes[1]["action"][3] = float("nan")
    path = _write(tmp_path, pendulum_episodes)
    with pytest.raises(
        DrlrError, match=r"'action' holds NaN or inf \(first at row 23 \(episode 1, step 3\)\)"
    ):
        load_demos(path, (3,), (1,))


def test_truncated_file_is_a_clear_error(tmp_path, pendulum_episodes):
    path = _write(tmp_path, pendulum_episodes)
    h5 = path / "data" / "main_data.hdf5"
    h5.write_bytes(h5.read_bytes()[: h5.stat().st_size // 3])
    with pytest.raises(DrlrError, match="cannot read the Minari dataset"):
        load_demos(path, (3,), (1,))


def test_missing_dataset_is_a_clear_error(tmp_path):
    with pytest.raises(DrlrError, match="no such demo dataset"):
        load_demos(tmp_path / "nothing", (3,), (1,))


def test_npz_import_derives_next_observations(tmp_path):
    obs = np.arange(12, dtype=np.float32).reshape(6, 2)
    term = np.array([0, 0, 1, 0, 0, 0], bool)
    trunc = np.array([0, 0, 0, 0, 0, 1], bool)
    np.savez(
        tmp_path / "d.npz",
        observations=obs,
        actions=np.zeros((6, 1), np.float32),
        rewards=np.arange(6.0),
        terminations=term,
        truncations=trunc,
    )
    demos = load_demos(tmp_path / "d.npz", (2,), (1,))
    # rows 0-2 (episode 1, terminal kept), rows 3-4 (episode 2), row 5 truncated without successor: dropped
    assert demos.shape == (5,)
    assert demos["next", "observation"][0].tolist() == obs[1].tolist()
    assert demos["next", "observation"][3].tolist() == obs[4].tolist()
    assert demos["next", "terminated"].reshape(-1).tolist() == [False, False, True, False, False]


def test_npz_with_next_observations_and_bad_rows(tmp_path):
    n = 4
    good = dict(
        observations=np.zeros((n, 2), np.float32),
        actions=np.zeros((n, 1), np.float32),
        rewards=np.zeros(n),
        terminations=np.zeros(n, bool),
        truncations=np.zeros(n, bool),
        next_observations=np.ones((n, 2), np.float32),
    )
    np.savez(tmp_path / "ok.npz", **good)
    assert load_demos(tmp_path / "ok.npz", (2,), (1,))["next", "observation"].sum() == 2 * n
    np.savez(tmp_path / "bad.npz", **{**good, "actions": np.zeros((n - 1, 1), np.float32)})
    with pytest.raises(DrlrError, match="'actions' has 3 rows, expected 4"):
        load_demos(tmp_path / "bad.npz", (2,), (1,))
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DrlrError, match="cannot read the .npz file"):
        load_demos(tmp_path / "junk.npz", (2,), (1,))


def test_mixed_sampler_tags_rows_and_updates_online_priorities_only(tmp_path, pendulum_episodes):
    demos = DemoStorage(read_minari(_write(tmp_path, pendulum_episodes)))
    online = make_online_replay(100, alpha=0.6, beta=0.4, scratch_dir=tmp_path / "mm")
    online.extend(as_transitions(torch.cat(pendulum_episodes, 0)))
    sampler = MixedSampler(online, demos, batch_size=16, demo_batch_size=8)
    batch = sampler.sample()
    assert batch.shape == (24,)
    assert batch["is_demo"].reshape(-1).tolist() == [False] * 16 + [True] * 8
    assert (batch["index"][16:] == -1).all() and (batch["index"][:16] >= 0).all()
    assert torch.equal(batch["priority_weight"][16:], torch.ones(8))
    tree = online.sampler._sum_tree
    before = torch.tensor([tree[i] for i in range(60)])
    batch.set("td_error", torch.full((24,), 5.0))
    sampler.update_priority(batch)
    after = torch.tensor([tree[i] for i in range(60)])
    touched = sorted(set(batch["index"][:16].tolist()))
    assert torch.allclose(
        after[touched], torch.full((len(touched),), (5.0 + 1e-8) ** 0.6), rtol=1e-4
    )
    untouched = [i for i in range(60) if i not in touched]
    assert torch.equal(after[untouched], before[untouched])


def test_alpha_zero_samples_uniformly(tmp_path, pendulum_episodes):
    online = make_online_replay(100, alpha=0.0, beta=0.4, scratch_dir=tmp_path / "mm")
    online.extend(as_transitions(torch.cat(pendulum_episodes, 0)))
    batch = online.sample(16)
    batch.set("td_error", torch.linspace(0, 100, 16))
    online.update_tensordict_priority(batch)
    counts = torch.bincount(online.sample(30_000)["index"], minlength=60).float()
    assert counts.std() / counts.mean() < 0.1  # uniform: ~500 each, no row favoured


@pytest.mark.parametrize("written", [30, 130])  # partly filled, and wrapped around (capacity 100)
def test_replay_checkpoint_round_trip_keeps_rows_priorities_and_cursor(tmp_path, written):
    def rows(n, start):
        return TensorDict(
            {"x": torch.arange(start, start + n, dtype=torch.float32).unsqueeze(-1)}, [n]
        )

    a = make_online_replay(100, alpha=0.6, beta=0.4, scratch_dir=tmp_path / "a")
    a.extend(rows(written, 0))
    sample = a.sample(16)
    sample.set("td_error", torch.rand(16) * 10)
    a.update_tensordict_priority(sample)
    save_replay(a, tmp_path / "ckpt")
    b = make_online_replay(100, alpha=0.6, beta=0.4, scratch_dir=tmp_path / "b")
    load_replay(b, tmp_path / "ckpt")
    n = len(a)
    assert len(b) == n and b._writer.state_dict() == a._writer.state_dict()
    assert torch.equal(b.storage.get(torch.arange(n))["x"], a.storage.get(torch.arange(n))["x"])
    idx = np.arange(n)
    assert np.array_equal(b.sampler._sum_tree[idx], a.sampler._sum_tree[idx])
    assert np.array_equal(b.sampler._min_tree[idx], a.sampler._min_tree[idx])
    for rb in (a, b):  # both continue writing at the same place
        rb.extend(rows(5, 1000))
    assert torch.equal(
        a.storage.get(torch.arange(len(a)))["x"], b.storage.get(torch.arange(len(b)))["x"]
    )
    assert sum(p.stat().st_size for p in (tmp_path / "ckpt").rglob("*") if p.is_file()) < 20_000


@pytest.mark.parametrize("storage", ["memory", "memmap"])
def test_uniform_replay_has_no_priority_trees_and_round_trips(tmp_path, pendulum_episodes, storage):
    from drlr.data import is_prioritized

    online = make_online_replay(100, 0.0, 0.4, tmp_path / "mm", storage=storage)
    assert not is_prioritized(online)
    online.extend(as_transitions(torch.cat(pendulum_episodes, 0)))
    sampler = MixedSampler(online, None, batch_size=16)
    batch = sampler.sample()
    assert "priority_weight" not in batch.keys() and batch["index"].min() >= 0
    batch.set("td_error", torch.rand(16))
    sampler.update_priority(batch)  # a no-op for a uniform buffer
    save_replay(online, tmp_path / "ckpt")
    again = make_online_replay(100, 0.0, 0.4, tmp_path / "mm2", storage=storage)
    load_replay(again, tmp_path / "ckpt")
    n = len(online)
    assert len(again) == n and again._writer.state_dict() == online._writer.state_dict()
    assert (again.storage.get(torch.arange(n)) == online.storage.get(torch.arange(n))).all()


def test_unknown_replay_storage_is_one_line(tmp_path):
    with pytest.raises(DrlrError, match="unknown replay.storage 'ssd'"):
        make_online_replay(10, 0.0, 0.4, tmp_path, storage="ssd")
