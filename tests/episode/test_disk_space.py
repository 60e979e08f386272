"""Which failures are a full disk (episode/disk_space.py): SQLite's ``disk I/O error`` is
one only where little space is left; a failing disk with room says it too."""

from __future__ import annotations

import errno
import sqlite3
from pathlib import Path

from gelloforce.episode.disk_space import LOW_FREE_BYTES, free_bytes, is_disk_full
from tests.app.small_disk import fill_disk, mounted_tmpfs


def test_unambiguous_signs_of_a_full_disk_count_wherever_the_write_went(tmp_path: Path) -> None:
    assert is_disk_full(OSError(errno.ENOSPC, "No space left on device"))
    assert is_disk_full(sqlite3.OperationalError("database or disk is full"), tmp_path)
    wrapped = RuntimeError("could not write the episode")
    wrapped.__cause__ = OSError(errno.EDQUOT, "Disk quota exceeded")
    assert is_disk_full(wrapped)
    assert not is_disk_full(OSError(errno.EIO, "Input/output error"), tmp_path)


def test_a_disk_io_error_is_a_full_disk_only_where_little_space_is_left(tmp_path: Path) -> None:
    io_error = sqlite3.OperationalError("disk I/O error")
    free = free_bytes(tmp_path)
    assert free is not None and free > LOW_FREE_BYTES  # this test's own disk has room
    assert not is_disk_full(io_error, tmp_path)  # a failing disk, not a full one
    assert not is_disk_full(io_error)  # where the write went is unknown: not said
    with mounted_tmpfs(tmp_path / "disk", "8m") as disk:
        fill_disk(disk)
        assert is_disk_full(io_error, disk)
        assert is_disk_full(io_error, disk / "data" / "not yet made")  # its nearest parent
