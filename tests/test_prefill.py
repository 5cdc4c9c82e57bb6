"""Demo transitions in the online replay before training (``demos.prefill_replay``).

The paper's methods default to ``all``, as the authors' code does (``algorithms/DRLR.py``,
``init()``: every transition of the demo file goes into the online replay memory); ``N`` copies the
first N rows and ``0`` none.
"""

from __future__ import annotations

import pytest
import torch
from conftest import FAST
from pendulum_demos import write_pendulum_demos

from drlr import DrlrError
from drlr.config import compose
from drlr.run.training import TrainingRun

DEMO_ROWS = 57  # write_pendulum_demos: 60 steps, 3 episodes; the loader keeps 57 transitions


def _built(tmp_path, algo: str, *extra: str) -> TrainingRun:
    demos = tmp_path / "demos.npz"
    if not demos.exists():
        write_pendulum_demos(demos)
    overrides = [
        *FAST,
        "env=pendulum",
        f"algo={algo}",
        "logger=csv",
        "ref.steps=5",
        "reference.eval_episodes=0",
        f"demos.path={demos}",
        f"run_dir={tmp_path / '-'.join((algo, *extra)).replace('=', '_')}",
        *extra,
    ]
    return TrainingRun(compose(overrides))


def _replay_rows(run: TrainingRun):
    return run.replay._storage._storage[: len(run.replay)]


@pytest.mark.parametrize("algo", ["drlr", "drlr_td3", "ibrl", "ibrl_sac", "drlr_qfilter"])
def test_the_papers_methods_start_with_every_demo_transition_in_replay(tmp_path, algo):
    run = _built(tmp_path, algo)
    rows = _replay_rows(run)
    assert len(run.replay) == len(run.demo_storage.demos) == DEMO_ROWS
    assert bool(rows["is_demo"].all())
    torch.testing.assert_close(rows["observation"], run.demo_storage.demos["observation"])
    torch.testing.assert_close(rows["action"], run.demo_storage.demos["action"])


@pytest.mark.parametrize("setting, rows", [("16", 16), ("0", 0), ("500", DEMO_ROWS)])
def test_a_number_copies_the_first_rows(tmp_path, setting, rows):
    run = _built(tmp_path, "drlr", f"demos.prefill_replay={setting}")
    assert len(run.replay) == rows
    if rows:
        torch.testing.assert_close(
            _replay_rows(run)["observation"], run.demo_storage.demos["observation"][:rows]
        )


def test_methods_without_a_reference_prefill_nothing(tmp_path):
    assert len(_built(tmp_path, "rlpd").replay) == 0


def test_every_demo_transition_must_fit_the_replay(tmp_path):
    with pytest.raises(
        DrlrError, match="prefill \\(57 demo transitions\\) exceeds the replay capacity 50"
    ):
        _built(tmp_path, "drlr", "replay.capacity=50")
    assert not (tmp_path / "drlr-replay.capacity_50").exists()
