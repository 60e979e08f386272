"""A full data disk, said as such: which folder, how much is free, that nothing was saved.

SQLite reports a full disk as ``OperationalError: database or disk is full`` (or, when
the journal cannot grow, ``disk I/O error``), and the file system as ``OSError`` with
``ENOSPC``. Both used to reach the client as ``500 internal error (OperationalError)``.
They are a 507 (Insufficient Storage) with a sentence an experimenter can act on, in
JSON or on the error page; the transaction was rolled back, so what was stored before
stays as it was.
"""

from __future__ import annotations

import errno
import shutil
from pathlib import Path

#: What SQLite says when a write found no space (SQLITE_FULL, or SQLITE_IOERR on the journal).
SQLITE_FULL_TEXTS = ("database or disk is full", "disk i/o error")


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` (or what it wraps) is a write that found no space."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        if isinstance(current, OSError) and current.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        if any(text in str(current).lower() for text in SQLITE_FULL_TEXTS):
            return True
        current = getattr(current, "orig", None) or current.__cause__ or current.__context__
    return False


def free_space_text(folder: Path) -> str:
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return "free space unknown"
    return f"{free / 2**20:.1f} MiB free"


def disk_full_message(data_dir: Path) -> str:
    return (
        f"the data disk is full ({data_dir}: {free_space_text(data_dir)}); nothing was "
        "saved by this request. Free some space and try again; what was saved before is kept"
    )
