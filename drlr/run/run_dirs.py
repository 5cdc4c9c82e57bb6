"""Where a training run writes, checked before it writes anything.

:func:`prepare_run_dir` refuses, in one line with the fix, a ``run_dir`` that is a file (or lies
under one) or cannot be written (:func:`check_run_dir_place`); takes the run-dir lock
(:mod:`drlr.run.run_lock`: one writer per run); then refuses a new run in a folder that already
holds a run (resume it instead) or files without a checkpoint (a run stopped before its first
checkpoint, or a folder of other files: reusing it would overwrite them;
:func:`check_run_dir_contents`). When building the run fails with a :class:`~drlr.DrlrError`,
:func:`remove_if_created` removes the folders it created, so a refused run leaves nothing behind.
:class:`drlr.run.training.TrainingRun` does both, for the command line and the Python API alike;
a write refused where the checks could not tell (root on a read-only sysfs) becomes one line too
(:func:`write_refused`).
"""

from __future__ import annotations

import datetime as dt
import os
import shutil
from pathlib import Path
from typing import Any

from drlr import DrlrError
from drlr.files.file_lock import FileLock
from drlr.files.paths import existing_ancestor, safe_name, writable
from drlr.run.run_lock import LOCK_NAME, lock_run_dir, release_run_dir


def default_run_dir(cfg: Any) -> Path:
    """``runs/<env>-<algo>-s<seed>-<time>``: the run dir of a run given no ``run_dir``; names
    made filesystem-safe (a gymnasium ``module:id`` env gives ``module_id``)."""
    stamp = f"{dt.datetime.now():%Y%m%d-%H%M%S}"
    env, algo = safe_name(str(cfg.env.name)) or "env", safe_name(str(cfg.algo.name)) or "algo"
    return Path(f"runs/{env}-{algo}-s{cfg.seed}-{stamp}")


def check_run_dir_place(path: str | os.PathLike, resume: bool = False) -> None:
    """Refuse a run dir that is a file, lies under one, or cannot be written."""
    path = Path(path)
    key = "resume" if resume else "run_dir"
    if path.exists() and not path.is_dir():
        raise DrlrError(f"{key}={path} is a file, not a folder: choose another {key}")
    base = existing_ancestor(path)
    if not base.is_dir():
        raise DrlrError(f"{key}={path}: {base} is a file, not a folder: choose another {key}")
    if not writable(base):
        raise DrlrError(
            f"{key}={path}: {base} is not writable: choose a writable {key}"
            + (" or copy the run somewhere writable and resume the copy" if resume else "")
        )


def check_run_dir_contents(path: str | os.PathLike, resume: bool = False) -> None:
    """Refuse a new run in a folder that holds a run or other files (the run-dir lock of
    :mod:`drlr.run.run_lock` does not count), and a resume whose checkpoints cannot be written."""
    path = Path(path)
    if resume:
        ckpts = path / "checkpoints"
        if ckpts.is_dir() and not writable(ckpts):
            raise DrlrError(
                f"resume={path}: {ckpts} is not writable: copy the run and resume the copy"
            )
        return
    if not path.is_dir():
        return
    if (path / "checkpoints").exists():
        raise DrlrError(
            f"{path} already holds a run: resume it with resume={path} or choose another run_dir"
        )
    if any(p.name != LOCK_NAME for p in path.iterdir()):
        raise DrlrError(
            f"run_dir={path} holds files but no checkpoint (a run stopped before its first "
            "checkpoint, or other files): delete it or choose another run_dir"
        )


def prepare_run_dir(
    cfg: Any, resume: str | os.PathLike | None
) -> tuple[Path, Path | None, FileLock]:
    """The run's folder, locked for this process and checked: ``(path, created, lock)``.

    The path is ``resume``, else ``cfg.run_dir``, else :func:`default_run_dir`, which is then
    written into ``cfg`` (and its saved config.yaml). Its place is checked
    (:func:`check_run_dir_place`), then its lock taken (:func:`drlr.run.run_lock.lock_run_dir`:
    a run another process writes is refused before its files are looked at), then its contents
    checked (:func:`check_run_dir_contents`). ``created``: the topmost folder this made (the run
    dir or an ancestor), None when the run dir was there before.
    """
    from omegaconf import read_write

    if not resume and not cfg.run_dir:
        with read_write(cfg):
            cfg.run_dir = str(default_run_dir(cfg))
    path = Path(resume or cfg.run_dir)
    check_run_dir_place(path, resume=bool(resume))
    created = _first_missing(path)
    try:
        lock = lock_run_dir(path, resume=bool(resume))
    except OSError as exc:  # where the checks could not tell (root on a read-only sysfs)
        remove_if_created(path, created)
        refused = write_refused(exc, path, bool(resume))
        if refused is None:
            raise
        raise refused from None
    try:
        check_run_dir_contents(path, resume=bool(resume))
    except DrlrError:
        release_run_dir(lock, undo=True)
        remove_if_created(path, created)
        raise
    return path, created, lock


def write_refused(exc: BaseException, path: Path, resume: bool) -> DrlrError | None:
    """One line for an ``OSError`` raised writing inside the run dir ``path``, else None."""
    name = getattr(exc, "filename", None) if isinstance(exc, OSError) else None
    if not name or not os.path.abspath(name).startswith(os.path.abspath(path)):
        return None
    key = "resume" if resume else "run_dir"
    return DrlrError(f"{key}={path}: cannot write {name} ({exc.strerror}): choose a writable {key}")


def _first_missing(path: Path) -> Path | None:
    """The topmost folder of ``path`` that does not exist yet (None when ``path`` exists)."""
    if path.exists():
        return None
    top = path.absolute()
    while not top.parent.exists():
        top = top.parent
    return top


def remove_if_created(path: str | os.PathLike, created: Path | None) -> None:
    """Remove the folders this command created (``created``, the topmost of them) when the run
    dir ``path`` holds no checkpoint."""
    path = Path(path)
    if created is not None and created.is_dir() and not (path / "checkpoints").exists():
        shutil.rmtree(created, ignore_errors=True)
