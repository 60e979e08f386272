"""Whether a write failed for want of space, and how much is free, said in words.

The episode writer (control's recorder) and the web app (its 507 answers) both turn a
full disk into a sentence naming the folder and its free space; this is where both look.
SQLite reports a full disk as ``OperationalError: database or disk is full`` (or, when
its journal cannot grow, ``disk I/O error``), the file system as ``OSError`` with
``ENOSPC``, and h5py wraps the latter in its own errors.
"""

from __future__ import annotations

import errno
import shutil
from pathlib import Path

#: What SQLite and HDF5 say when a write found no space (SQLITE_FULL, SQLITE_IOERR on
#: the journal, HDF5's text of ENOSPC).
DISK_FULL_TEXTS = ("database or disk is full", "disk i/o error", "no space left on device")


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` (or what it wraps) is a write that found no space."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        if isinstance(current, OSError) and current.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        if any(text in str(current).lower() for text in DISK_FULL_TEXTS):
            return True
        current = getattr(current, "orig", None) or current.__cause__ or current.__context__
    return False


def free_space_text(folder: Path) -> str:
    """``"3.2 MiB free"`` on ``folder``'s file system (or the nearest folder above it that
    exists), ``"free space unknown"`` if even that cannot be asked."""
    folder = Path(folder)
    while not folder.exists() and folder.parent != folder:
        folder = folder.parent
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return "free space unknown"
    return f"{free / 2**20:.1f} MiB free"
