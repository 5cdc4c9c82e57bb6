"""The `drlr` commands besides train: demos record, expert, ref train (and their input errors)."""

from conftest import run_cli

from drlr.data import read_minari


def _one_error_line(res):
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    return res.returncode == 2 and len(lines) == 1 and ": error: " in lines[0]


def test_demos_record_expert_and_ref_train(tmp_path):
    out = tmp_path / "mc"
    res = run_cli(
        "demos", "record", "env=mountain_car", "n=2", f"out={out}", "seed=1", cwd=tmp_path
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert "wrote 2 episodes" in res.stdout
    demos = read_minari(out)
    assert demos["episode"].unique().tolist() == [0, 1] and demos["next", "terminated"].sum() == 2

    again = run_cli("demos", "record", "env=mountain_car", "n=2", f"out={out}", cwd=tmp_path)
    assert _one_error_line(again) and "already exists" in again.stderr

    res = run_cli("expert", "env=mountain_car", "episodes=2", cwd=tmp_path)
    assert res.returncode == 0 and "success=1" in res.stdout, res.stderr[-2000:]

    ref = tmp_path / "ref.pt"
    res = run_cli(
        "ref",
        "train",
        "env=mountain_car",
        f"demos={out}",
        "ref.steps=50",
        f"out={ref}",
        cwd=tmp_path,
    )
    assert res.returncode == 0 and ref.exists(), res.stderr[-2000:]
    assert "bc on" in res.stdout and "demo action MSE" in res.stdout

    wrong = run_cli("train", "env=pendulum", "algo=drlr", f"demos.path={out}", cwd=tmp_path)
    assert (
        _one_error_line(wrong)
        and "'observation' has shape (" in wrong.stderr
        and "expected (N, 3)" in wrong.stderr
    )

    mismatch = run_cli(
        "train",
        "env=mountain_car",
        "algo=drlr",
        f"demos.path={out}",
        f"reference.checkpoint={tmp_path / 'nope.pt'}",
        cwd=tmp_path,
    )
    assert _one_error_line(mismatch) and "not found" in mismatch.stderr


def test_unknown_arguments_are_one_clear_line(tmp_path):
    for args in (
        ["expert", "env=mountain_car", "episdes=3"],
        ["demos", "list"],
        ["eval"],
        ["ref", "train", "env=mountain_car"],
    ):
        res = run_cli(*args, cwd=tmp_path)
        assert _one_error_line(res), (args, res.stderr)
