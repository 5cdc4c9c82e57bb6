"""The throughput work must not change what is learned: today's short runs against the recorded ones.

``tests/data/learning_golden.json`` was recorded with ``tests/learning_golden.py`` before the loop
optimisations of ``docs/performance.md`` (commit 0ba5b12). On the machine that recorded it the runs
reproduce it bitwise; the tolerance below only absorbs the rounding of other CPUs' matrix kernels
over 250 updates (a changed formula or a changed random draw moves these numbers by far more).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from learning_golden import ALGOS, record

GOLDEN = json.loads((Path(__file__).parent / "data" / "learning_golden.json").read_text())


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("golden")


@pytest.mark.parametrize("algo", ALGOS)
def test_same_seed_same_curves_as_before_the_optimisations(algo, root):
    got, want = record(algo, root), GOLDEN[algo]
    assert set(got["scalars"]) == set(want["scalars"])
    for name, rows in want["scalars"].items():
        steps = [r[0] for r in got["scalars"][name]]
        assert steps == [r[0] for r in rows], name  # same logging frames
        torch.testing.assert_close(
            torch.tensor([r[1] for r in got["scalars"][name]]),
            torch.tensor([r[1] for r in rows]),
            rtol=1e-3,
            atol=1e-3,
            msg=f"{algo} {name}",
        )
    for name, values in want["weights"].items():
        torch.testing.assert_close(
            torch.tensor(got["weights"][name]), torch.tensor(values), rtol=1e-3, atol=1e-4
        )
