"""The paths users import keep working across the package's restructuring (issue 25)."""

import subprocess
import sys
from importlib.metadata import entry_points

import pytest


@pytest.mark.parametrize(
    "module, name",
    [
        ("drlr.data", "DemoStorage"),
        ("drlr.data", "transitions"),
        ("drlr.selection", "ActionSelector"),
        ("drlr.config", "compose"),
        ("drlr.trainer", "train"),
        ("drlr.trainer", "TrainingRun"),
        ("drlr.cli", "main"),
        ("drlr.envs", "make_env"),
        ("drlr.collectors", "make_collector"),
        ("drlr.losses", "DRLRLoss"),
    ],
)
def test_documented_path(module, name):
    mod = __import__(module, fromlist=[name])
    assert callable(getattr(mod, name))


def test_losses_all():
    import drlr.losses

    assert sorted(drlr.losses.__all__) == [
        "ALGORITHMS",
        "Algorithm",
        "BuildContext",
        "DRLRLoss",
        "IBRLLoss",
        "LossOptions",
        "OptimizerGroup",
        "SelectionLoss",
        "check_loss",
        "make_algorithm",
        "register_algorithm",
    ]
    for name in drlr.losses.__all__:
        assert hasattr(drlr.losses, name)


def test_the_drlr_command_and_python_m():
    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "drlr"]
    assert script.value == "drlr.cli:main"
    out = subprocess.run(
        [sys.executable, "-m", "drlr.cli", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.startswith("drlr ")
