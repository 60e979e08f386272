"""Whether a write failed for want of space, and how much is free, said in words.

The episode writer (control's recorder) and the web app (its 507 answers) both turn a
full disk into a sentence naming the folder and its free space; this is where both look.
SQLite reports a full disk as ``OperationalError: database or disk is full`` (or, when
its journal cannot grow, ``disk I/O error``, which a failing disk says too: read as full
only where little space is left), the file system as ``OSError`` with ``ENOSPC``, and
h5py wraps the latter in its own errors.
"""

from __future__ import annotations

import errno
import shutil
from pathlib import Path

#: What SQLite and HDF5 say when a write found no space (SQLITE_FULL, HDF5's text of
#: ENOSPC): a full disk whatever the disk holds.
DISK_FULL_TEXTS = ("database or disk is full", "no space left on device")
#: What SQLite says when its journal could not grow (SQLITE_IOERR), which a full disk
#: causes and so does a failing one: a full disk only where the folder has less than
#: :data:`LOW_FREE_BYTES` free, else the I/O error it says it is.
AMBIGUOUS_TEXTS = ("disk i/o error",)
#: Free space below which an ambiguous I/O error is read as a full disk (SQLite's
#: journal for one transaction of this app is far smaller).
LOW_FREE_BYTES = 64 * 2**20


def is_disk_full(exc: BaseException, folder: Path | None = None) -> bool:
    """Whether ``exc`` (or what it wraps) is a write that found no space.

    ``folder`` is where the write went: an ambiguous SQLite ``disk I/O error`` counts as a
    full disk only where that folder's file system has little space left (without a
    folder it cannot be told, and it does not count: "the disk is full" sends someone to
    free space on a disk that may be failing instead)."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        if isinstance(current, OSError) and current.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        text = str(current).lower()
        if any(t in text for t in DISK_FULL_TEXTS):
            return True
        if folder is not None and any(t in text for t in AMBIGUOUS_TEXTS):
            free = free_bytes(folder)
            if free is not None and free < LOW_FREE_BYTES:
                return True
        current = getattr(current, "orig", None) or current.__cause__ or current.__context__
    return False


def free_bytes(folder: Path) -> int | None:
    """Free bytes on ``folder``'s file system (or the nearest folder above it that
    exists); None if even that cannot be asked."""
    folder = Path(folder)
    while not folder.exists() and folder.parent != folder:
        folder = folder.parent
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return None


def free_space_text(folder: Path) -> str:
    """``"3.2 MiB free"`` on ``folder``'s file system (or the nearest folder above it that
    exists), ``"free space unknown"`` if even that cannot be asked."""
    free = free_bytes(folder)
    return "free space unknown" if free is None else f"{free / 2**20:.1f} MiB free"
