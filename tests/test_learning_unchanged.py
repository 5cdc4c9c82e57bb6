"""The throughput work must not change what is learned: today's short runs against the recorded ones.

Two checks, both against ``tests/data/learning_golden.json`` (``tests/learning_golden.py`` says
how it is recorded):

- the first gradient steps of every algo, on any x86-64 machine, within ``EARLY_TOLERANCE``:
  other CPUs' kernels (SIMD width, the order of a sum) change a loss by about 1e-7 relative
  there, measured with ``ATEN_CPU_CAPABILITY=default|avx2`` and MKL's instruction switches; a
  changed formula or random draw moves it by orders of magnitude more;
- the full 250-step curves, on a machine with a recorded entry (same CPU model, kernels and torch),
  where the same code reproduces them bitwise. Elsewhere that check is skipped and says the one
  command that records this machine's entry.
"""

from __future__ import annotations

import pytest
import torch
from learning_golden import ALGOS, EARLY_FRAMES, FULL_FRAMES, load, machine, machine_key, record

GOLDEN = load()
EARLY_TOLERANCE = {"rtol": 1e-5, "atol": 1e-6}
SAME_MACHINE_TOLERANCE = {"rtol": 1e-6, "atol": 1e-7}  # float32 printed and read back


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("golden")


def assert_same_run(got: dict, want: dict, algo: str, tolerance: dict) -> None:
    assert set(got["scalars"]) == set(want["scalars"])
    for name, rows in want["scalars"].items():
        steps = [r[0] for r in got["scalars"][name]]
        assert steps == [r[0] for r in rows], name  # same logging frames
        torch.testing.assert_close(
            torch.tensor([r[1] for r in got["scalars"][name]]),
            torch.tensor([r[1] for r in rows]),
            **tolerance,
            msg=lambda m, name=name: f"{algo} {name}: {m}",
        )
    for name, values in want["weights"].items():
        torch.testing.assert_close(
            torch.tensor(got["weights"][name]),
            torch.tensor(values),
            **tolerance,
            msg=lambda m, name=name: f"{algo} weights {name}: {m}",
        )


@pytest.mark.parametrize("algo", ALGOS)
def test_first_gradient_steps_as_recorded_on_any_cpu(algo, root):
    assert_same_run(record(algo, root, EARLY_FRAMES), GOLDEN["early"][algo], algo, EARLY_TOLERANCE)


@pytest.mark.parametrize("algo", ALGOS)
def test_full_curves_as_recorded_on_this_machine(algo, root):
    entry = GOLDEN["full"].get(machine_key())
    if entry is not None and algo not in entry["runs"]:
        pytest.skip(
            f"no full curves of {algo} recorded for this machine ({machine()}); at a commit whose "
            "maths you trust, run `python tests/learning_golden.py --add-algos` to record them"
        )
    if entry is None:
        pytest.skip(
            f"no full curves recorded for this machine ({machine()}); at a commit whose maths you "
            "trust, run `python tests/learning_golden.py --add-machine` to record them"
        )
    assert_same_run(
        record(algo, root, FULL_FRAMES), entry["runs"][algo], algo, SAME_MACHINE_TOLERANCE
    )


def test_machine_key_tells_kernel_settings_apart(monkeypatch):
    here = machine_key()
    assert machine_key() == here
    monkeypatch.setenv(
        "MKL_ENABLE_INSTRUCTIONS", machine().get("MKL_ENABLE_INSTRUCTIONS", "") + "2"
    )
    assert machine_key() != here


def test_log_and_evaluation_intervals_do_not_change_what_is_learned(root):
    """Diagnostics draw a replay batch and evaluations roll out episodes; neither may move the
    generators that training draws from."""
    quiet = record("drlr", root, EARLY_FRAMES, ("log_interval=1000",))
    busy = record(
        "drlr", root, EARLY_FRAMES, ("log_interval=10", "eval.interval=20", "eval.episodes=1")
    )
    assert busy["weights"] == quiet["weights"]
