"""RoundMean: the update round's means of the stepper's scalars, as TorchRL's trainer computes them."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from drlr.run.round_mean import RoundMean


def torchrl_round_mean(steps: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """TorchRL ``Trainer.optim_steps``'s running mean, key by key (its exact formula)."""
    average = None
    for j, values in enumerate(steps):
        losses = TensorDict(values, [])
        if average is None:
            average = losses
        else:
            for key, item in losses.items():
                average.set(key, average.get(key) * j / (j + 1) + item / (j + 1))
    return dict(average.items())


def random_steps(n: int, keys=("loss_qvalue", "loss_actor", "alpha", "entropy"), seed=0):
    g = torch.Generator().manual_seed(seed)
    return [
        {k: torch.randn((), generator=g) * 10 ** (i % 3) for i, k in enumerate(keys)}
        for _ in range(n)
    ]


def test_packed_means_are_bitwise_torchrls():
    steps = random_steps(200)
    mean = RoundMean()
    for values in steps:
        mean.add(values)
    got, want = mean.pop(), torchrl_round_mean(steps)
    assert list(got) == list(want)
    for key in want:
        assert torch.equal(got[key], want[key]), key


def test_pop_starts_the_next_round_and_an_empty_round_is_empty():
    mean = RoundMean()
    assert mean.pop() == {}
    for values in random_steps(3):
        mean.add(values)
    mean.pop()
    second = random_steps(5, seed=1)
    for values in second:
        mean.add(values)
    got = mean.pop()
    assert mean.steps == 0
    for key, value in torchrl_round_mean(second).items():
        assert torch.equal(got[key], value)


def test_a_key_first_seen_mid_round_averages_from_there():
    steps = random_steps(4, keys=("a", "b"))
    steps[2]["c"] = torch.tensor(3.0)
    steps[3]["c"] = torch.tensor(5.0)
    mean = RoundMean()
    for values in steps:
        mean.add(values)
    got = mean.pop()
    assert torch.equal(got["a"], torchrl_round_mean([{"a": s["a"]} for s in steps])["a"])
    assert float(got["c"]) == 4.0


def test_mixed_dtypes_are_averaged_key_by_key_without_promotion():
    steps = [
        {"x": torch.tensor(1.0), "n": torch.tensor(2.0, dtype=torch.float64)} for _ in range(3)
    ]
    steps[1]["x"] = torch.tensor(4.0)
    mean = RoundMean()
    for values in steps:
        mean.add(values)
    got = mean.pop()
    assert got["x"].dtype == torch.float32 and got["n"].dtype == torch.float64
    assert float(got["x"]) == 2.0 and float(got["n"]) == 2.0


def test_gradients_are_not_kept():
    w = torch.ones((), requires_grad=True)
    mean = RoundMean()
    mean.add({"loss": w * 2})
    mean.add({"loss": w * 4})
    got = mean.pop()["loss"]
    assert not got.requires_grad and float(got) == 3.0
