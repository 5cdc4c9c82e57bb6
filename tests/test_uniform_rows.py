"""Uniform rows read from the storage's tensors equal TorchRL's ``sample`` (same draw, same rows)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import (
    LazyMemmapStorage,
    LazyTensorStorage,
    TensorDictPrioritizedReplayBuffer,
    TensorDictReplayBuffer,
)
from torchrl.envs.transforms import Compose, RewardScaling

from drlr.data import DemoStorage, MixedSampler, make_online_replay
from drlr.data.uniform_rows import mixed_uniform_rows, reads_uniform_rows, uniform_rows


def transitions(n: int, demo: bool = False, seed: int = 0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "observation": torch.randn(n, 5, generator=g),
            "action": torch.randn(n, 2, generator=g),
            "is_demo": torch.full((n, 1), demo),
            "next": {
                "observation": torch.randn(n, 5, generator=g),
                "reward": torch.randn(n, 1, generator=g),
                "done": torch.rand(n, 1, generator=g) < 0.1,
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
                "truncated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )


def assert_same(got: TensorDict, want: TensorDict) -> None:
    assert list(got.keys(True, True)) == list(want.keys(True, True))
    assert got.batch_size == want.batch_size
    for key, value in want.items(True, True):
        assert got.get(key).dtype == value.dtype, key
        assert torch.equal(got.get(key), value), key


@pytest.mark.parametrize("storage", ["memory", "memmap"])
def test_online_rows_equal_torchrls_sample(storage, tmp_path):
    replay = make_online_replay(1000, 0.0, 0.4, tmp_path, storage)
    replay.extend(transitions(300))
    assert reads_uniform_rows(replay)
    torch.manual_seed(4)
    want = [replay.sample(64) for _ in range(3)]
    torch.manual_seed(4)
    got = [uniform_rows(replay, 64) for _ in range(3)]
    for g, w in zip(got, want, strict=True):
        assert_same(g, w)


def test_mixed_rows_equal_two_torchrl_samples_and_a_cat():
    replay = make_online_replay(1000, 0.0, 0.4, None, "memory")
    replay.extend(transitions(300))
    demos = DemoStorage(transitions(40, demo=True, seed=1))
    torch.manual_seed(7)
    online, demo = replay.sample(32), demos.sample(16)
    demo.set("index", torch.full((16,), -1, dtype=online["index"].dtype))
    want = torch.cat([online, demo.select(*online.keys(True, True))], 0)
    torch.manual_seed(7)
    got = mixed_uniform_rows(replay, 32, demos, 16)
    assert_same(got, want)
    assert got["is_demo"][32:].all() and not got["is_demo"][:32].any()


def test_the_mixed_sampler_reads_rows_only_where_the_draw_is_torchrls():
    uniform = make_online_replay(100, 0.0, 0.4, None, "memory")
    prioritized = make_online_replay(100, 0.6, 0.4, None, "memory")
    transformed = TensorDictReplayBuffer(
        storage=LazyTensorStorage(100), transform=Compose(RewardScaling(0.0, 2.0))
    )
    demos = DemoStorage(transitions(10, demo=True))
    assert MixedSampler(uniform, demos, 8, 4)._uniform
    assert not MixedSampler(prioritized, demos, 8, 4)._uniform
    assert not reads_uniform_rows(transformed)
    assert isinstance(prioritized, TensorDictPrioritizedReplayBuffer)
    assert reads_uniform_rows(TensorDictReplayBuffer(storage=LazyMemmapStorage(10)))


def test_an_empty_buffer_says_so():
    replay = make_online_replay(100, 0.0, 0.4, None, "memory")
    replay.extend(transitions(3))
    replay.empty()
    with pytest.raises(RuntimeError, match="empty"):
        uniform_rows(replay, 4)
