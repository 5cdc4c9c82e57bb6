"""Single output files a command writes (``drlr ref train out=``, ``drlr export out=``, a run's
``reference.pt``): checked before any work, then written through a temporary file.

:func:`check_output_file` refuses, in one line with the fix, an output path that is a folder,
lies under a file or cannot be written, before the command trains or exports anything.
:func:`atomic_output` yields a temporary path beside the target and renames it into place when
the block ends without an error, so the file appears complete or not at all. ``mkstemp`` creates
its file with mode 0600 whatever the umask; the file is given the mode ``open(path, "w")`` would
give (0666 minus the umask: 0644 under umask 022) before the rename, so a controller running as
another user can read an exported policy like the run's other files.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from drlr import DrlrError
from drlr.files.paths import existing_ancestor, writable


def current_umask() -> int:
    """The process's umask, read from ``/proc`` where it can be (setting it is process-wide)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def check_output_file(path: str | os.PathLike, example: str, key: str = "out") -> Path:
    """``path`` if a file can be written there, else a one-line :class:`~drlr.DrlrError`
    (``example``: a file name the message suggests when ``path`` is a folder)."""
    path = Path(path)
    if path.is_dir():
        raise DrlrError(f"{key}={path} is a folder: name a file, e.g. {key}={path / example}")
    base = existing_ancestor(path.parent)
    if not base.is_dir():
        raise DrlrError(f"{key}={path}: {base} is a file, not a folder: choose another {key}")
    if not writable(base):
        raise DrlrError(f"{key}={path}: {base} is not writable: choose a writable {key}")
    return path


@contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[str]:
    """A temporary path beside ``path``; it becomes ``path`` (umask mode) when the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
