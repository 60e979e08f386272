"""Issue 29 item 2, the rest: the CLI's follower kinds, the control endpoints, the
loop's defaults and the real rig's scheduling options come from one place each
(``control.follower.FOLLOWERS``, ``control.ipc.ControlEndpoints``, ``control.loop.LoopConfig``,
``app.commands.options``), so a new robot kind, another default port or gain is one edit,
seen by every command and by serve."""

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


LOOP_COMMANDS = ("control", "record", "eval")


def test_the_loop_defaults_are_loop_configs_in_every_command() -> None:
    from gelloforce.control.feedback.registry import law_names
    from gelloforce.control.loop import LoopConfig

    defaults = LoopConfig()
    parser = build_parser()
    for command in LOOP_COMMANDS:
        assert _action(parser, command, "controller").default == defaults.controller, command
        assert tuple(_action(parser, command, "controller").choices) == law_names(), command
        assert _action(parser, command, "k_f").default == defaults.k_f, command
    for command in ("control", "record"):
        assert _action(parser, command, "rate_hz").default == defaults.rate_hz, command


def test_a_changed_loop_default_reaches_every_command(monkeypatch: pytest.MonkeyPatch) -> None:
    """The one edit: LoopConfig's field default; no command restates it."""
    from gelloforce.control.loop import LoopConfig

    monkeypatch.setattr(LoopConfig.__dataclass_fields__["k_f"], "default", 0.011)
    monkeypatch.setattr(LoopConfig.__dataclass_fields__["rate_hz"], "default", 100.0)
    parser = build_parser()
    for command in LOOP_COMMANDS:
        assert _action(parser, command, "k_f").default == 0.011, command
    assert parser.parse_args(["control"]).rate_hz == 100.0
    assert "default 0.011" in _action(parser, "record", "k_f").help


def test_the_real_rig_scheduling_options_are_the_same_in_control_and_record() -> None:
    parser = build_parser()
    for dest in ("leader_bus", "realtime_setup", "cpu_latency"):
        control, record = (_action(parser, c, dest) for c in ("control", "record"))
        assert (control.choices, control.default, control.help) == (
            record.choices,
            record.default,
            record.help,
        ), dest


def test_an_experiment_runs_table_is_four_tasks_by_default_everywhere() -> None:
    """The CLI, the web job form and the runner's config all default to Table I's four
    simulated tasks (once they defaulted to the two that were simulated first)."""
    from gelloforce.app.web.jobs.kinds import ExperimentParams
    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.learning.paper_protocol import PAPER_SETTINGS
    from gelloforce.sim.task_names import TABLE_I_TASKS

    assert ExperimentConfig().tasks == TABLE_I_TASKS
    default = ",".join(TABLE_I_TASKS)
    assert _action(build_parser(), "experiment", "tasks").default == default
    assert ExperimentParams().tasks == default == PAPER_SETTINGS["tasks"]
