"""Write failures (a full disk, a quota, a file-size limit) told in one line.

A write that fails for want of space ends a command with one :class:`~drlr.DrlrError` line
saying what was being written, why it failed and what to do, instead of a traceback. The
errors counted: ``ENOSPC`` (no space left on the device), ``EDQUOT`` (a disk quota) and
``EFBIG`` (a file-size limit, ``ulimit -f``), as ``OSError``; torch's checkpoint writer reports
the same failures as a ``RuntimeError`` of its own (``unexpected pos``, ``file write failed``),
which :func:`write_failure_reason` reads when the caller knows it was writing.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from drlr import DrlrError

DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
_TORCH_WRITE_FAILURES = ("unexpected pos", "file write failed", "No space left")


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` is a write that failed for want of space (see the module docstring)."""
    if isinstance(exc, OSError):
        return exc.errno in DISK_FULL_ERRNOS
    return isinstance(exc, RuntimeError) and any(m in str(exc) for m in _TORCH_WRITE_FAILURES)


def write_failure_reason(exc: BaseException, path: str | os.PathLike | None = None) -> str:
    """``<file>: <why>`` for a failed write, in words (the file from the error where it has one)."""
    name = getattr(exc, "filename", None) or path
    if isinstance(exc, OSError) and exc.strerror:
        why = exc.strerror
    elif is_disk_full(exc):
        why = "the write failed (a full disk, a quota or a file-size limit)"
    else:
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
    return f"{name}: {why}" if name else why


SPACE_HINT = "free space on that disk (or raise its quota or file-size limit)"


def require_room(folder: str | os.PathLike, nbytes: int, what: str) -> None:
    """Refuse, before writing, ``nbytes`` into ``folder`` when its disk has less free space or a
    file-size limit (``ulimit -f``) is lower: for writers that cannot fail cleanly mid-write
    (HDF5 ends the process when a write fails after its file is open)."""
    import resource
    import shutil

    from drlr.files.paths import existing_ancestor

    free = shutil.disk_usage(existing_ancestor(Path(folder))).free
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    room = min(free, limit) if limit != resource.RLIM_INFINITY else free
    if nbytes > room:
        short = "its disk has" if room == free else "the file-size limit (ulimit -f) allows"
        raise DrlrError(
            f"{what} needs about {nbytes:,} bytes in {folder} and {short} {room:,}: "
            f"{SPACE_HINT}; nothing was written"
        )
