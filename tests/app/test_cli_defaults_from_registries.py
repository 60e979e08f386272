"""Issue 29 item 2, the rest: the CLI's follower kinds and the control endpoints come from
one place each (``control.follower.FOLLOWERS``, ``control.ipc.ControlEndpoints``), so a
new robot kind or another default port is one edit, seen by every command and by serve."""

from __future__ import annotations

import pytest

from gelloforce.app.cli import build_parser
from gelloforce.app.web.settings import Settings
from gelloforce.control import follower as followers
from gelloforce.control.ipc import ControlEndpoints

FOLLOWER_COMMANDS = ("control", "record", "eval")


def _subcommand(parser, name):
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices[name]


def _action(parser, command: str, dest: str):
    return next(a for a in _subcommand(parser, command)._actions if a.dest == dest)


def test_a_follower_kind_added_to_the_registry_is_offered_by_every_command(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(followers.FOLLOWERS, "fr3_duo", followers.FOLLOWERS["fr3"])
    parser = build_parser()
    for command in FOLLOWER_COMMANDS:
        action = _action(parser, command, "follower")
        assert action.choices == sorted(followers.FOLLOWERS), command
        assert action.default == followers.DEFAULT_FOLLOWER
    assert parser.parse_args(["control", "--follower", "fr3_duo"]).follower == "fr3_duo"


def test_the_control_endpoints_have_one_default() -> None:
    defaults = ControlEndpoints()
    parser = build_parser()
    assert _action(parser, "control", "command_endpoint").default == defaults.command
    assert _action(parser, "control", "telemetry_endpoint").default == defaults.telemetry
    settings = Settings(data_dir="unused")
    assert (settings.control_command, settings.control_telemetry) == (
        defaults.command,
        defaults.telemetry,
    )
