"""An exclusive lock on a file that the kernel releases when its holder dies: :class:`FileLock`.

An ``fcntl.flock`` on an open file: taken without waiting (a second taker learns at once that the
lock is held), held while the file stays open, and released by the kernel when the holding
process exits, SIGKILL included, so a lock never goes stale. The holder writes who it is
(``pid``, host, start time) into the file, which a refused taker reads back for its message.

On a network filesystem ``flock`` may hold only on one machine (NFS before Linux 2.6.12 locks
locally; some FUSE and SMB mounts ignore it): two machines can then both take it. Keep run dirs
that several machines can reach on a local disk, or give each machine its own.
"""

from __future__ import annotations

import datetime as dt
import fcntl
import os
import socket
from pathlib import Path


class FileLock:
    """An exclusive, non-blocking ``flock`` on ``path`` (see the module docstring)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.fd: int | None = None
        self.created = False  # the file was made by this acquire

    @property
    def held(self) -> bool:
        return self.fd is not None

    def acquire(self) -> bool:
        """Take the lock: True, or False when another open file holds it (nothing changes)."""
        try:
            fd, created = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644), True
        except FileExistsError:
            fd, created = os.open(self.path, os.O_RDWR), False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        self.fd, self.created = fd, created
        self._previous = b"" if created else _read_all(fd)
        self._stat = os.fstat(fd)
        self._write_holder()
        return True

    def _write_holder(self) -> None:
        """``pid=<pid> host=<host> since=<time>`` into the file (best effort: a full disk leaves
        the lock held with an empty file)."""
        since = dt.datetime.now().astimezone().isoformat(timespec="seconds")
        text = f"pid={os.getpid()} host={socket.gethostname()} since={since}\n"
        try:
            os.ftruncate(self.fd, 0)
            os.pwrite(self.fd, text.encode(), 0)
        except OSError:
            pass

    def holder(self) -> dict[str, str]:
        """What the holder wrote (``pid``, ``host``, ``since``), as far as it is readable."""
        try:
            text = self.path.read_text()
        except OSError:
            return {}
        fields = (part.partition("=") for part in text.split())
        return {key: value for key, sep, value in fields if sep}

    def release(self, undo: bool = False) -> None:
        """Give the lock up (closing the file releases it). ``undo``: leave the file as this
        acquire found it (deleted when it made it, else the last holder's words and times put back),
        for a command refused after taking the lock, which then changed nothing."""
        if self.fd is None:
            return
        if undo and self.created:
            self.path.unlink(missing_ok=True)
        elif undo:
            try:
                os.ftruncate(self.fd, 0)
                os.pwrite(self.fd, self._previous, 0)
                os.utime(self.fd, ns=(self._stat.st_atime_ns, self._stat.st_mtime_ns))
            except OSError:
                pass
        os.close(self.fd)
        self.fd = None


def _read_all(fd: int) -> bytes:
    """The whole content of the open file ``fd`` (a lock file: a line)."""
    try:
        return os.pread(fd, 1 << 16, 0)
    except OSError:
        return b""
