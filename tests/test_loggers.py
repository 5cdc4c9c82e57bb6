"""Loggers: W&B mode resolution without an account, CSV and TensorBoard fan-out."""

import pytest

from drlr import DrlrError
from drlr.run.loggers import make_logger, wandb_mode


def test_auto_mode_is_offline_without_api_key(monkeypatch, tmp_path):
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.netrc
    monkeypatch.setenv("NETRC", str(tmp_path / "none"))
    assert wandb_mode("auto") == "offline"
    assert wandb_mode("disabled") == "disabled"
    with pytest.raises(DrlrError, match="logger.wandb.mode"):
        wandb_mode("sometimes")


def test_csv_and_tensorboard_receive_every_scalar(tmp_path):
    logger = make_logger({"backends": ["csv", "tensorboard"]}, tmp_path, "exp")
    logger.log_scalar("eval/return", 3.5, step=100)
    logger.log_scalar("eval/return", 4.5, step=200)
    logger.log_hparams({"seed": 1, "algo": {"name": "sac"}})
    logger.shutdown()
    assert (tmp_path / "metrics" / "scalars" / "eval" / "return.csv").read_text().split() == [
        "100,3.5",
        "200,4.5",
    ]
    assert list((tmp_path / "tensorboard").rglob("events.out.tfevents.*"))


def test_unknown_backend_is_a_clear_error(tmp_path):
    with pytest.raises(DrlrError, match="unknown logger backend 'mlflow2'"):
        make_logger({"backends": ["mlflow2"]}, tmp_path, "exp")


def test_resume_drops_rows_after_the_checkpoint_and_a_cut_last_row(tmp_path):
    from drlr.run.loggers import drop_scalars_after

    path = tmp_path / "metrics" / "scalars" / "train" / "loss.csv"
    path.parent.mkdir(parents=True)
    path.write_text("100,1.0\n200,2.0\n300,3.0\n3")  # killed while writing "300,..." of another row
    assert drop_scalars_after(tmp_path, 200) == 2
    assert path.read_text() == "100,1.0\n200,2.0\n"
