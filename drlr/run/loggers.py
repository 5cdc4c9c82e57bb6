"""Metric loggers: TorchRL's CSV, TensorBoard and W&B loggers behind one fan-out logger.

``logger.backends`` lists the backends of a run (default ``[csv, wandb]``). W&B's ``mode`` is
``auto`` by default: online when an API key is configured (``WANDB_API_KEY`` or ``wandb login``)
and the W&B host answers, offline otherwise (no account or network needed; the run lands in
``<run_dir>/wandb/offline-run-*`` and can be uploaded later with ``wandb sync``). Every metric is
logged at step = collected frames. The W&B run id is kept in the checkpoint so that a resumed run
continues the same W&B run.
"""

from __future__ import annotations

import netrc
import os
import socket
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from torchrl.record.loggers import CSVLogger, Logger, TensorboardLogger, WandbLogger

from drlr import DrlrError
from drlr.config.schema import LOGGER_BACKENDS


def _wandb_host() -> str:
    return (
        urlparse(os.environ.get("WANDB_BASE_URL", "https://api.wandb.ai")).hostname
        or "api.wandb.ai"
    )


def _has_wandb_key(host: str) -> bool:
    if os.environ.get("WANDB_API_KEY"):
        return True
    try:
        return netrc.netrc().authenticators(host) is not None
    except (FileNotFoundError, netrc.NetrcParseError):
        return False


def _reachable(host: str, timeout: float = 2.0) -> bool:
    try:
        with socket.create_connection((host, 443), timeout=timeout):
            return True
    except OSError:
        return False


def wandb_mode(mode: str) -> str:
    """Resolve ``auto`` to ``online`` or ``offline``; pass ``online``/``offline``/``disabled`` through."""
    if mode not in ("auto", "online", "offline", "disabled"):
        raise DrlrError(
            f"logger.wandb.mode must be auto, online, offline or disabled, got {mode!r}"
        )
    if mode != "auto":
        return mode
    host = _wandb_host()
    return "online" if _has_wandb_key(host) and _reachable(host) else "offline"


def flatten_config(cfg: Mapping[str, Any], prefix: str = "") -> dict[str, int | float | str | bool]:
    """``{"algo": {"lr": 1}}`` -> ``{"algo.lr": 1}``; lists and None become strings."""
    out: dict[str, int | float | str | bool] = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_config(value, name + "."))
        else:
            out[name] = value if isinstance(value, int | float | str | bool) else str(value)
    return out


class MultiLogger(Logger):
    """Fans every call out to several TorchRL loggers."""

    def __init__(self, loggers: Mapping[str, Logger], exp_name: str, log_dir: str) -> None:
        self.loggers = dict(loggers)
        super().__init__(exp_name=exp_name, log_dir=log_dir)

    def _create_experiment(self) -> None:
        return None

    @property
    def wandb(self) -> WandbLogger | None:
        return self.loggers.get("wandb")

    def log_scalar(self, name: str, value: float, step: int | None = None) -> None:
        for logger in self.loggers.values():
            logger.log_scalar(name, float(value), step=step)

    def log_video(self, name: str, video: Any, step: int | None = None, **kwargs: Any) -> None:
        for logger in self.loggers.values():
            logger.log_video(name, video, step=step, **kwargs)

    def log_video_file(self, name: str, path: str | os.PathLike, step: int) -> None:
        """Upload an already encoded video file to W&B (CSV/TensorBoard keep the file on disk)."""
        if self.wandb is not None:
            import wandb

            self.wandb.experiment.log({name: wandb.Video(str(path))}, step=step)

    def log_hparams(self, cfg: Mapping[str, Any]) -> None:
        """The resolved config: nested for W&B, flattened to ``a.b`` scalars for the others."""
        flat = flatten_config(cfg)
        for name, logger in self.loggers.items():
            logger.log_hparams(dict(cfg) if name == "wandb" else flat)

    def log_histogram(self, name: str, data: Sequence, **kwargs: Any) -> None:
        for logger in self.loggers.values():
            logger.log_histogram(name, data, **kwargs)

    def run_id(self) -> str | None:
        """The W&B run id (None without W&B)."""
        return None if self.wandb is None else self.wandb.experiment.id

    def flush(self, timeout: float | None = None) -> None:
        for logger in self.loggers.values():
            logger.flush(timeout)

    def shutdown(self, timeout: float | None = None) -> None:
        for logger in self.loggers.values():
            logger.shutdown(timeout)

    def __repr__(self) -> str:
        return f"MultiLogger({', '.join(self.loggers)})"


def make_logger(
    logger_cfg: Mapping[str, Any],
    run_dir: str | os.PathLike,
    exp_name: str,
    run_id: str | None = None,
    config: Mapping[str, Any] | None = None,
) -> MultiLogger:
    """Build the run's loggers under ``run_dir``; ``run_id`` resumes a W&B run."""
    run_dir = Path(run_dir)
    loggers: dict[str, Logger] = {}
    for backend in logger_cfg["backends"]:
        if backend == "csv":
            loggers["csv"] = CSVLogger(exp_name="metrics", log_dir=str(run_dir))
        elif backend == "tensorboard":
            loggers["tensorboard"] = TensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir))
        elif backend == "wandb":
            loggers.update(
                _wandb_logger(logger_cfg.get("wandb", {}), run_dir, exp_name, run_id, config)
            )
        else:
            raise DrlrError(
                f"unknown logger backend {backend!r}: choose from {', '.join(LOGGER_BACKENDS)}"
            )
    return MultiLogger(loggers, exp_name=exp_name, log_dir=str(run_dir))


def _wandb_logger(
    wandb_cfg: Mapping[str, Any],
    run_dir: Path,
    exp_name: str,
    run_id: str | None,
    config: Mapping[str, Any] | None,
) -> dict[str, Logger]:
    mode = wandb_mode(wandb_cfg.get("mode", "auto"))
    if mode == "disabled":
        return {}
    os.environ["WANDB_MODE"] = mode
    os.environ.setdefault("WANDB_SILENT", "true")
    logger = WandbLogger(
        exp_name=exp_name,
        offline=mode == "offline",
        save_dir=str(run_dir),
        id=run_id,
        project=wandb_cfg.get("project", "drlr"),
        entity=wandb_cfg.get("entity"),
        group=wandb_cfg.get("group"),
        tags=list(wandb_cfg.get("tags") or []),
        config=dict(config or {}),
        log_env_packages=False,
    )
    return {"wandb": logger}


def drop_scalars_after(run_dir: str | os.PathLike, frames: int) -> int:
    """Remove the CSV scalar rows logged after ``frames`` (a resumed run collects those frames
    again and logs them anew, so each step appears once), and a last row cut short by a kill (no
    line end: its step could read as another one). Returns the number of rows removed.

    Only the CSV backend is rewritten: W&B refuses steps below its last one, so a resumed W&B
    run keeps the values first logged for the re-collected frames and continues after them.
    """
    removed = 0
    root = Path(run_dir) / "metrics" / "scalars"
    for path in root.rglob("*.csv") if root.is_dir() else ():
        lines = path.read_text().splitlines(keepends=True)
        kept = [ln for ln in lines if ln.endswith("\n") and not _after(ln, frames)]
        if len(kept) != len(lines):
            removed += len(lines) - len(kept)
            tmp = path.with_name(path.name + ".tmp")
            tmp.write_text("".join(kept))
            os.replace(tmp, path)
    return removed


def _after(line: str, frames: int) -> bool:
    try:
        return float(line.split(",", 1)[0]) > frames
    except ValueError:
        return False
