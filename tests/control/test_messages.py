"""control/messages.py: every control-process message survives the wire, and a message
that does not match its schema is refused with the field's name (issue 14, item 4)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gelloforce.control import messages as msg
from gelloforce.control.ipc import pack, unpack
from gelloforce.control.process import ControlProcess

from .message_samples import COMMAND_ARGS, every_command, status, telemetry


@pytest.mark.parametrize("command", every_command(), ids=lambda c: c.command)
def test_every_command_round_trips_through_msgpack(command):
    assert msg.decode_command(unpack(pack(command.to_wire()))) == command


def test_status_and_telemetry_round_trip_through_msgpack():
    for message in (status(), status(fault="follower fault: gone", can_recover=True)):
        assert msg.ControlStatus.from_wire(unpack(pack(message.to_wire()))) == message
    for message in (telemetry(3), telemetry(4, tau_ext_true=None, hand_target=None)):
        assert msg.Telemetry.from_wire(unpack(pack(message.to_wire()))) == message


def test_numpy_values_become_plain_values_on_the_wire():
    sample = telemetry(q_leader=np.arange(7.0), k_f=np.float64(0.01), tick=np.int64(5))
    wire = unpack(pack(sample.to_wire()))
    assert wire["q_leader"] == list(range(7)) and type(wire["tick"]) is int
    assert msg.Telemetry.from_wire(wire).q_leader == [float(i) for i in range(7)]


def test_every_command_needs_the_arguments_it_declares():
    for name, args in COMMAND_ARGS.items():
        required = [
            f.name
            for f in dataclasses.fields(msg.COMMANDS[name])
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        ]
        for missing in required:
            partial = {k: v for k, v in args.items() if k != missing}
            with pytest.raises(msg.MessageError, match=f"missing field '{missing}'"):
                msg.decode_command({"command": name, "args": partial})


@pytest.mark.parametrize(
    ("request_", "error"),
    [
        ({"command": "__import__"}, "unknown command '__import__'"),
        ({"args": {}}, "unknown command None"),
        ([1, 2], "a request must be a map"),
        ({"command": "set_kf", "args": [0.1]}, "set_kf must be a map"),
        ({"command": "set_kf", "args": {"k_f": "0.1"}}, "set_kf.k_f must be a number"),
        ({"command": "set_kf", "args": {"k_f": True}}, "set_kf.k_f must be a number"),
        ({"command": "set_kf", "args": {"k_f": 0.1, "gain": 2}}, r"unknown field\(s\) \['gain'\]"),
        ({"command": "reset_task", "args": {"seed": 1.5}}, "reset_task.seed must be an integer"),
        ({"command": "set_hand_target", "args": {"q_rad": 0.1, "gripper": 0}}, "must be a list"),
        (
            {"command": "set_hand_target", "args": {"q_rad": [0.0, "x"], "gripper": 0}},
            r"set_hand_target.q_rad\[1\] must be a number",
        ),
        ({"command": "stop_episode", "args": {"success": 1}}, "must be true or false"),
        ({"command": "set_compensation", "args": {"on": "yes"}}, "must be true or false"),
    ],
)
def test_malformed_requests_name_what_is_wrong(request_, error):
    with pytest.raises(msg.MessageError, match=error):
        msg.decode_command(request_)


def test_optional_arguments_take_their_defaults():
    assert msg.decode_command({"command": "reset_task"}) == msg.ResetTask(seed=None)
    assert msg.decode_command({"command": "stop_episode", "args": None}) == msg.StopEpisode()


def test_a_renamed_or_missing_telemetry_field_is_refused_by_name():
    wire = telemetry().to_wire()
    renamed = {
        ("leader_current_ma" if k == "leader_goal_current_ma" else k): v for k, v in wire.items()
    }
    with pytest.raises(msg.MessageError, match=r"unknown field\(s\) \['leader_current_ma'\]"):
        msg.Telemetry.from_wire(renamed)
    del wire["tau_ext"]
    with pytest.raises(msg.MessageError, match="missing field 'tau_ext'"):
        msg.Telemetry.from_wire(wire)
    with pytest.raises(msg.MessageError, match="status.engaged must be true or false"):
        msg.ControlStatus.from_wire({**status().to_wire(), "engaged": "yes"})


def test_nan_is_a_number_on_the_wire_and_the_loop_refuses_it():
    # The schema checks types; values are the receiver's to judge (loop.set_kf refuses
    # NaN with its allowed range, tests/control/test_control_auth.py).
    command = msg.decode_command({"command": "set_kf", "args": {"k_f": math.nan}})
    assert isinstance(command, msg.SetKf) and math.isnan(command.k_f)


def test_the_plots_use_telemetry_fields_only():
    view = telemetry(9).plot_view()
    assert set(view) == set(msg.Telemetry.PLOT_FIELDS) and view["tick"] == 9


def test_a_nan_torque_reaches_the_operator_page_as_null_not_as_invalid_json():
    """A browser's JSON.parse refuses NaN: one NaN tau_ext (a robot's estimate) froze
    the operator page's plots while its status still said "live"."""
    import json

    tau = [0.1, math.nan, 0.3, math.inf, 0.5, 0.6, 0.7]
    view = telemetry(9, tau_ext=tau, k_f=math.nan).plot_view()
    assert view["tau_ext"] == [0.1, None, 0.3, None, 0.5, 0.6, 0.7] and view["k_f"] is None
    json.dumps(view, allow_nan=False)  # what the browser can parse


def test_the_control_process_answers_every_command_with_its_reply_type():
    """Each command has one ``@handles`` method, annotated to return the command's own
    reply type (or a Future of it): a new command without a handler fails at import."""
    import typing
    from concurrent.futures import Future

    from gelloforce.control.process import _HANDLERS

    assert set(_HANDLERS) == set(msg.COMMANDS.values())
    for command, (name, _thread) in _HANDLERS.items():
        returned = typing.get_type_hints(getattr(ControlProcess, name))["return"]
        if typing.get_origin(returned) is Future:
            (returned,) = typing.get_args(returned)
        assert returned is command.reply_type, (command.__name__, returned)


def test_a_command_without_a_handler_or_with_two_is_refused():
    from gelloforce.control.process import _handler_table, handles

    class Missing:
        @handles(msg.Status)
        def status(self, _: msg.Status) -> msg.ControlStatus: ...

    with pytest.raises(TypeError, match="no handler for .*Engage"):
        _handler_table(Missing)

    class Twice(ControlProcess):
        @handles(msg.Engage)
        def engage_again(self, _: msg.Engage) -> msg.Engagement: ...

    with pytest.raises(TypeError, match="Engage has two handlers"):
        _handler_table(Twice)


def test_a_command_must_name_its_reply_type():
    with pytest.raises(TypeError, match="must derive from Command\\[ReplyType\\]"):

        @msg._command
        @dataclasses.dataclass(frozen=True)
        class Untyped(msg.Command):  # type: ignore[type-arg]
            command = "untyped"


@pytest.mark.parametrize("command", every_command(), ids=lambda c: c.command)
def test_every_reply_round_trips_and_a_wrong_one_is_named(command):
    reply_type = command.reply_type
    if reply_type is msg.ControlStatus:
        reply = status()
    else:
        values = {bool: True, int: 3, float: 0.5, str: "x", list[float]: [0.1] * 7}
        hints = __import__("typing").get_type_hints(reply_type)
        reply = reply_type(
            **{f.name: values.get(hints[f.name]) for f in dataclasses.fields(reply_type)}
        )
    assert command.decode_reply(unpack(pack(reply.to_wire()))) == reply
    with pytest.raises(msg.MessageError, match=f"reply to {command.command!r}"):
        command.decode_reply({"bogus": 1})
