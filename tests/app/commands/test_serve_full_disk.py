"""`gelloforce serve` on a full data disk says so and exits, and loses nothing (issue 28,
item 7): it used to end in uvicorn's traceback, ``sqlite3.OperationalError: disk I/O
error``. On a real tmpfs the test mounts and fills."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from tests.app.small_disk import fill_disk, mounted_tmpfs


@pytest.mark.parametrize("first_start", [True, False], ids=["fresh", "existing data"])
def test_serve_on_a_full_disk_says_so_and_keeps_what_is_stored(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], first_start: bool
) -> None:
    from gelloforce.app.cli import main
    from gelloforce.app.commands.serve import _prepare_data_dir, settings_from_args
    from gelloforce.app.web.security.tokens import load_or_create_secret_key

    with mounted_tmpfs(tmp_path / "disk", "8m") as disk:
        data = disk / "data"
        argv = ["serve", "--data-dir", str(data), "--no-control", "--port", "1"]
        if not first_start:  # the data folder an earlier start made
            _prepare_data_dir(settings_from_args(_parse(argv)))
            load_or_create_secret_key(data)
        filler = fill_disk(disk)
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "cannot start: the data disk is full" in err and str(data) in err, err
        assert "Traceback" not in err
        filler.unlink()  # space again: nothing was lost, and it starts
        if not first_start:
            with sqlite3.connect(data / "gelloforce.sqlite3") as db:
                assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        _prepare_data_dir(settings_from_args(_parse(argv)))


def _parse(argv: list[str]):
    import argparse

    from gelloforce.app.commands import serve

    parser = argparse.ArgumentParser()
    serve.register(parser.add_subparsers())
    return parser.parse_args(argv)


def test_serve_on_a_damaged_database_says_so_and_changes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Not a traceback: a sentence naming the file, and the file left as it was for
    whoever recovers it (``sqlite3 FILE .recover``)."""
    from gelloforce.app.cli import main

    data = tmp_path / "data"
    data.mkdir()
    damaged = data / "gelloforce.sqlite3"
    garbage = bytes(range(256)) * 64
    damaged.write_bytes(garbage)
    assert main(["serve", "--data-dir", str(data), "--no-control", "--port", "1"]) == 2
    err = capsys.readouterr().err
    assert f"the database {damaged} cannot be read" in err and ".recover" in err, err
    assert "Traceback" not in err
    assert damaged.read_bytes() == garbage
