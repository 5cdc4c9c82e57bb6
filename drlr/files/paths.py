"""Paths and names on disk: file-safe names, the nearest existing folder, writability."""

from __future__ import annotations

import os
import re
from pathlib import Path

_UNSAFE = re.compile(r"[^A-Za-z0-9_.+-]+")


def safe_name(text: str) -> str:
    """``text`` as a file name: runs of other characters than letters, digits and ``_.+-``
    become ``_``."""
    return _UNSAFE.sub("_", text).strip("_")


def existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (absolute)."""
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def writable(folder: Path) -> bool:
    """Whether a file can be created in ``folder``: its permissions for this user and a
    read-only mount. Nothing is created to find out, so a refused command leaves even the
    folder's modification time unchanged."""
    try:
        read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False
    return not read_only and os.access(folder, os.W_OK | os.X_OK)
