"""A full data disk, said as such: which folder, how much is free, that nothing was saved.

SQLite reports a full disk as ``OperationalError: database or disk is full`` (or, when
the journal cannot grow, ``disk I/O error``), and the file system as ``OSError`` with
``ENOSPC`` (both recognised by :mod:`gelloforce.episode.disk_space`). Both used to
reach the client as ``500 internal error (OperationalError)``. They are a 507 (Insufficient Storage) with a sentence an experimenter can act on, in
JSON or on the error page; the transaction was rolled back, so what was stored before
stays as it was.
"""

from __future__ import annotations

from pathlib import Path

from gelloforce.episode.disk_space import free_space_text, is_disk_full

__all__ = ["disk_full_message", "free_space_text", "is_disk_full"]


def disk_full_message(data_dir: Path) -> str:
    return (
        f"the data disk is full ({data_dir}: {free_space_text(data_dir)}); nothing was "
        "saved by this request. Free some space and try again; what was saved before is kept"
    )
