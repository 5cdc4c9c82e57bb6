"""One writer per run: the run-dir lock.

Every command that writes a run (``drlr train`` with ``run_dir=`` or ``resume=``, a sweep's
cells, :class:`drlr.run.training.TrainingRun` from Python) takes an exclusive lock on
``<run dir>/.lock`` (:class:`drlr.files.file_lock.FileLock`) before it writes anything, and holds
it until it ends (the process exits, or, from Python, its ``train()`` returns). A second writer
ends at once with one line naming the holder's pid and host; the first never notices. The kernel
releases the lock when its holder dies (SIGKILL, a machine's crash that ends the process), so a
killed run resumes at once, with no stale lock to delete. Readers (``drlr eval``, ``drlr report``,
``drlr export``) take no lock and keep working on a live run. docs/resume.md says what the lock
promises, on a network filesystem too.
"""

from __future__ import annotations

import os
from pathlib import Path

from drlr import DrlrError
from drlr.files.file_lock import FileLock

LOCK_NAME = ".lock"
_HELD: dict[str, FileLock] = {}  # run dirs this process holds (a second TrainingRun reuses it)


def lock_run_dir(path: str | os.PathLike, resume: bool) -> FileLock:
    """Take ``path``'s lock (creating the folder when it is new), or raise one line naming the
    holder. A run dir this process already holds is handed back as it is."""
    path = Path(path)
    key = os.path.realpath(path)
    held = _HELD.get(key)
    if held is not None and held.held:
        return held
    path.mkdir(parents=True, exist_ok=True)
    lock = FileLock(path / LOCK_NAME)
    if not lock.acquire():
        raise DrlrError(in_use_line(path, lock, resume))
    _HELD[key] = lock
    return lock


def release_run_dir(lock: FileLock | None, undo: bool = False) -> None:
    """Give the run dir up (from Python: another process may write it now); ``undo``: a
    command refused after taking the lock leaves the lock file as it found it."""
    if lock is None:
        return
    for key, held in list(_HELD.items()):
        if held is lock:
            del _HELD[key]
    lock.release(undo)


def in_use_line(path: Path, lock: FileLock, resume: bool) -> str:
    """The refusal: which run, who holds it, what to do."""
    info = lock.holder()
    who = "another drlr process"
    if info.get("pid"):
        who = f"drlr process {info['pid']}" + (f" on {info['host']}" if info.get("host") else "")
    since = f" since {info['since']}" if info.get("since") else ""
    key = "resume" if resume else "run_dir"
    stop = f"stop it (kill {info['pid']})" if info.get("pid") else "stop it"
    return (
        f"{key}={path} is in use: {who} is writing it{since} (it holds {path / LOCK_NAME}); "
        f"wait for it to end, or {stop} and continue with drlr train resume={path}"
    )
