"""``algo.imports``: a user's module that registers a selection rule is imported by ``drlr train``
and by every collector worker, so the rule acts and bootstraps from the command line
(drlr.config.code_imports)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from learning_golden import OVERRIDES
from pendulum_demos import write_pendulum_demos

from drlr.files.safe_io import code_entries

USER_RULES = '''
import torch
from drlr.selection import STATE, Rule, register_rule


def always_mu(q_rl, q_ref, **_):
    """mu acts and bootstraps at every state."""
    return torch.ones_like(q_rl, dtype=torch.bool), q_ref


register_rule(Rule("user_always_mu", side=STATE, choose=always_mu))
'''


def drlr(*args: str, cwd: Path, pythonpath: Path) -> subprocess.CompletedProcess:
    """The ``drlr`` command as a user runs it, with their code on PYTHONPATH."""
    env = {**os.environ, "PYTHONPATH": str(pythonpath), "WANDB_MODE": "offline"}
    command = Path(sys.executable).parent / "drlr"
    return subprocess.run(
        [str(command), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


def _column(run_dir: Path, key: str) -> list[float]:
    (path,) = (run_dir / "metrics" / "scalars").rglob(f"{key}.csv")
    with path.open() as f:
        return [float(row[1]) for row in csv.reader(f)]


@pytest.fixture(scope="module")
def user(tmp_path_factory):
    root = tmp_path_factory.mktemp("user")
    (root / "code").mkdir()
    (root / "code" / "my_rules.py").write_text(textwrap.dedent(USER_RULES))
    write_pendulum_demos(root / "demos.npz")
    return root


def _train(user: Path, run: str, *extra: str) -> subprocess.CompletedProcess:
    # the selector acts from the first frame (no uniform-random warm-up)
    overrides = [o for o in OVERRIDES if not o.startswith(("collector.", "init_random_frames"))]
    return drlr(
        "train",
        *overrides,
        "total_frames=200",
        "algo=ibrl_sac",
        f"demos.path={user / 'demos.npz'}",
        f"run_dir={user / run}",
        "collector=multisync",
        "collector.num_workers=2",
        "collector.frames_per_batch=10",
        "init_random_frames=0",
        *extra,
        cwd=user,
        pythonpath=user / "code",
    )


def test_a_rule_from_a_user_module_acts_in_the_collector_workers(user):
    proc = _train(user, "run", "algo.imports=[my_rules]", "algo.rule=user_always_mu")
    assert proc.returncode == 0, proc.stderr[-2000:]
    run_dir = user / "run"
    # mu took every action the two worker processes collected, and every critic target
    acting = _column(run_dir, "acting/ref_selected")
    assert acting and all(v == 1.0 for v in acting)
    assert _column(run_dir, "bootstrap_ref_selected")[-1] == 1.0
    # the saved config names the module: opening the run later is code, refused without allow_code
    saved = (run_dir / "config.yaml").read_text()
    assert any("algo.imports=[my_rules]" in e for e in code_entries(yaml.safe_load(saved)))


def test_without_its_import_the_rule_is_unknown_in_one_line(user):
    proc = _train(user, "no-import", "algo.rule=user_always_mu")
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "user_always_mu" in proc.stderr
    assert not (user / "no-import").exists()


def test_a_module_that_does_not_import_is_one_line(user):
    proc = _train(user, "missing", "algo.imports=[not_a_module_of_yours]")
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and "algo.imports: cannot import 'not_a_module_of_yours'" in line
    proc = _train(user, "string", "algo.imports=my_rules")
    assert proc.returncode == 2 and "algo.imports" in proc.stderr
