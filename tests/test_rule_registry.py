"""A selection rule registered from outside the package is read by the schema, the bootstrap, the
acting selector and the export check (drlr.selection.registry)."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
from learning_golden import OVERRIDES  # noqa: E402
from pendulum_demos import write_pendulum_demos  # noqa: E402

from drlr import DrlrError  # noqa: E402
from drlr.config import compose  # noqa: E402
from drlr.selection import STATE, Rule, get_rule, register_rule, rule_names  # noqa: E402
from drlr.trainer import TrainingRun  # noqa: E402


def always_mu(q_rl, q_ref, **_):
    """A toy rule: the reference acts and bootstraps at every state."""
    return torch.ones_like(q_rl, dtype=torch.bool), q_ref


TOY = register_rule(Rule("always_mu", side=STATE, choose=always_mu))


def _last(run_dir: Path, key: str) -> float:
    (path,) = (run_dir / "metrics" / "scalars").rglob(f"{key}.csv")
    with path.open() as f:
        return float(list(csv.reader(f))[-1][1])


def test_a_toy_rule_registered_outside_trains_with_mu_everywhere(tmp_path):
    write_pendulum_demos(tmp_path / "demos.npz")
    run_dir = tmp_path / "run"
    cfg = compose(
        [
            *OVERRIDES,
            "total_frames=300",
            "algo=ibrl_sac",
            "algo.rule=always_mu",
            f"demos.path={tmp_path / 'demos.npz'}",
            f"run_dir={run_dir}",
        ]
    )
    TrainingRun(cfg).train()
    assert _last(run_dir, "bootstrap_ref_selected") == 1.0  # every critic target used mu
    assert _last(run_dir, "acting/ref_selected") == 1.0  # and mu took every collected action


def test_the_registry_lists_and_refuses():
    assert "always_mu" in rule_names() and get_rule("always_mu") is TOY
    assert rule_names()[:6] == (
        "drlr",
        "drlr_per_sample",
        "drlr_nearest",
        "ibrl",
        "ibrl_soft",
        "none",
    )
    with pytest.raises(DrlrError, match="already registered"):
        register_rule(
            Rule("always_mu", side=STATE, choose=lambda q_rl, q_ref, **_: (q_rl > 0, q_ref))
        )
    with pytest.raises(DrlrError, match="unknown side"):
        register_rule(Rule("elsewhere", side="moon", choose=always_mu))
    with pytest.raises(DrlrError, match="unknown selection rule 'best'"):
        get_rule("best")


def test_a_toy_rule_is_not_exported_as_a_hybrid_file():
    from drlr.export.nets import _exportable_rules

    assert "always_mu" not in _exportable_rules()
    assert {"drlr", "drlr_per_sample", "ibrl", "ibrl_soft"} <= set(_exportable_rules())
