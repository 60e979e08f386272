"""`gelloforce serve` (app/commands/serve.py): help example, settings from flags and env."""

from __future__ import annotations

import pytest

from gelloforce.app.cli import CommandError, build_parser, main
from gelloforce.app.commands.serve import settings_from_args


def test_help_has_examples(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["serve", "--help"])
    out = capsys.readouterr().out
    assert "gelloforce serve" in out and "GELLOFORCE_ADMIN_PASSWORD" in out


def test_flags_override_env_and_defaults_stay_on_loopback(
    monkeypatch: pytest.MonkeyPatch, tmp_path
) -> None:
    monkeypatch.setenv("GELLOFORCE_PORT", "9001")
    args = build_parser().parse_args(["serve", "--data-dir", str(tmp_path), "--no-control"])
    settings = settings_from_args(args)
    assert settings.host == "127.0.0.1" and settings.port == 9001 and not settings.start_control
    assert settings.database_url == f"sqlite:///{tmp_path / 'gelloforce.sqlite3'}"
    args = build_parser().parse_args(["serve", "--port", "9002", "--viser-port", "0"])
    assert settings_from_args(args).port == 9002


def test_bad_settings_are_a_clear_error() -> None:
    args = build_parser().parse_args(["serve", "--host", "my laptop"])
    with pytest.raises(CommandError, match="host must be an IP address"):
        settings_from_args(args)
    args = build_parser().parse_args(["serve", "--port", "70000"])
    with pytest.raises(CommandError, match="port"):
        settings_from_args(args)
