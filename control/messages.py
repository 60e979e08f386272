"""The control process's messages, typed once for both sides of the socket.

Four kinds cross the ZeroMQ sockets of ``control/ipc.py``: a **command** (one
dataclass per command the control process understands, its fields the arguments),
the **reply** each command is answered with (its own dataclass: ``Command[R]`` names
``R``, so ``client.request(Engage())`` is an :class:`Engagement` to the type checker and
to find-references, not a ``dict[str, Any]``), the **status** that ``status`` answers
(:class:`ControlStatus`), and one **telemetry** sample per tick (:class:`Telemetry`). The control process builds them,
the web app, the viewer and the benchmarks read them, and both go through
:func:`to_wire` / the classes' ``from_wire``, so a renamed or retyped field fails in
the one place that checks messages, with the field's name, not as a silent ``None``
three modules away.

On the wire a message is a msgpack map of plain values (lists, floats, strings: never
pickle, which would let whoever reaches the socket run code in the robot's owner).
Decoding checks every field against its annotation: a missing, unknown or mistyped
field is a :class:`MessageError` naming it. Only the shapes of the types used here are
understood (``float``, ``int``, ``bool``, ``str``, ``list[float]``, ``dict[str, ...]``,
``X | None``, and ``object``: a free-form value, passed through): a new field of another
type fails the round-trip test in ``tests/control/test_messages.py`` until this module
learns it.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import ClassVar, Generic, TypeVar, Union, cast, get_args, get_origin

import numpy as np


class MessageError(ValueError):
    """A message that does not match its schema; the text names the field and why."""


# -- checking plain values against annotations ----------------------------------------------


def _check(value: object, annotation: object, where: str) -> object:
    """``value`` converted to ``annotation``'s plain form, or MessageError naming ``where``."""
    origin, args = get_origin(annotation), get_args(annotation)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) != 1:
            raise TypeError(f"{where}: only 'X | None' unions are supported")
        return _check(value, inner[0], where)
    if annotation is object:  # free-form (``dict[str, object]``): passed through as is
        return value
    if annotation is bool:
        if not isinstance(value, bool | np.bool_):
            raise MessageError(f"{where} must be true or false, got {value!r}")
        return bool(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise MessageError(f"{where} must be an integer, got {value!r}")
        return int(value)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise MessageError(f"{where} must be a number, got {value!r}")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise MessageError(f"{where} must be a string, got {value!r}")
        return value
    if origin is list:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, list | tuple):
            raise MessageError(f"{where} must be a list, got {type(value).__name__}")
        return [_check(v, args[0], f"{where}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise MessageError(f"{where} must be a map, got {type(value).__name__}")
        return {
            _check(k, args[0], f"{where} key"): _check(v, args[1], f"{where}[{k!r}]")
            for k, v in value.items()
        }
    raise TypeError(f"{where}: annotation {annotation!r} is not supported on the wire")


_HINTS: dict[type, dict[str, object]] = {}


def _hints(cls: type) -> dict[str, object]:
    """The resolved annotations of ``cls`` (cached: decoding runs for every sample)."""
    hints = _HINTS.get(cls)
    if hints is None:
        hints = _HINTS[cls] = typing.get_type_hints(cls)
    return hints


M = TypeVar("M")


def _decode_fields(cls: type[M], data: object, what: str) -> M:
    """Build dataclass ``cls`` from map ``data``: every field present, none unknown."""
    if not isinstance(data, dict):
        raise MessageError(f"{what} must be a map, got {type(data).__name__}")
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise MessageError(f"{what}: unknown field(s) {unknown}; known: {sorted(fields)}")
    values = {}
    for name, f in fields.items():
        if name in data:
            values[name] = _check(data[name], hints[name], f"{what}.{name}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise MessageError(f"{what}: missing field {name!r}")
    return cls(**values)


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _field_names(cls: type) -> tuple[str, ...]:
    names = _FIELD_NAMES.get(cls)
    if names is None:
        names = _FIELD_NAMES[cls] = tuple(f.name for f in dataclasses.fields(cls))
    return names


def _plain(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def to_wire(message: object) -> dict[str, object]:
    """A message dataclass as a map of plain values.

    Not checked field by field: the sender's types are the type checker's business, and
    telemetry is encoded on the loop thread every tick. The receiver checks
    (``from_wire``), which is where a mismatch between two versions shows.
    """
    return {name: _plain(getattr(message, name)) for name in _field_names(type(message))}


# -- status -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ControlStatus:
    """The answer to ``status``: the loop's state and the control process's own."""

    engaged: bool
    estop: bool
    fault: str | None
    """Why the loop is faulted (a bus failure, a contact limit, a robot fault), or None."""
    controller: str
    k_f: float
    k_f_max: float
    k_f_safe_max: float
    passivity_guard: bool
    rate_hz: float
    overruns: int
    bus_errors: int
    tick: int
    bias_calibrated: bool
    measured_rate_hz: float
    recording: bool
    episode_steps: int
    recording_aborted: str | None
    task: str | None
    sim: bool
    can_recover: bool
    """Whether the follower reports faults and ``recover`` exists for it."""
    bus: dict[str, object]
    """The leader bus's counters (``control/dynamixel/bus.py`` ``BusStats``)."""
    compensation: bool = False
    """Whether leader compensation is on (issue 17)."""
    recording_dropped: int = 0
    """Rows of the episode being recorded that the tick dropped because the writer
    thread was too far behind (control/recorder.py); 0 when none."""
    recording_backlog: int = 0
    """Rows waiting for the recorder's writer thread."""
    realtime: str = ""
    """How the loop runs: its thread's scheduling and the CPU wake-up latency request
    (``control/realtime_setup.py``), e.g. "SCHED_FIFO 60; CPU wake-up latency held ..."."""

    @classmethod
    def from_wire(cls, data: object) -> ControlStatus:
        return _decode_fields(cls, data, "status")

    def to_wire(self) -> dict[str, object]:
        return to_wire(self)


# -- replies ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Reply:
    """What the control process answers a command with (besides ``ok``)."""

    def to_wire(self) -> dict[str, object]:
        return to_wire(self)


@dataclass(frozen=True)
class Engagement(Reply):
    engaged: bool


@dataclass(frozen=True)
class EstopLatch(Reply):
    estop: bool


@dataclass(frozen=True)
class Recovery(Reply):
    recovered: bool
    fault: str | None
    """The loop's fault after the recovery (None: cleared, ``engage`` is allowed)."""


@dataclass(frozen=True)
class ControllerReply(Reply):
    controller: str
    """The law the loop runs now."""


@dataclass(frozen=True)
class GainReply(Reply):
    k_f: float
    """The gain the loop applies now."""


@dataclass(frozen=True)
class CompensationReply(Reply):
    compensation: bool


@dataclass(frozen=True)
class HandTargetReply(Reply):
    hand_target: list[float]


@dataclass(frozen=True)
class TaskReset(Reply):
    seed: int
    """The seed the task's objects were placed with."""


@dataclass(frozen=True)
class EpisodeOpened(Reply):
    path: str
    """Where the episode appears once it is finished."""


@dataclass(frozen=True)
class EpisodeWritten(Reply):
    path: str
    steps: int
    """Rows written."""
    dropped: int
    """Rows the tick dropped because the writer thread was too far behind."""


@dataclass(frozen=True)
class EpisodeDiscarded(Reply):
    discarded: bool


@dataclass(frozen=True)
class Stopping(Reply):
    stopping: bool


# -- commands ---------------------------------------------------------------------------------

#: Covariant: ``R`` is only ever returned (``decode_reply``), so every command is a
#: ``Command[object]``, the type of "some command" in the registry and the handlers.
R = TypeVar("R", covariant=True)


@dataclass(frozen=True)
class Command(Generic[R]):
    """A request to the control process; ``command`` is its name on the wire, ``R`` the
    type of its reply (read off the class's base by :func:`_command`, so it is said once)."""

    command: ClassVar[str]
    #: The reply's dataclass: ``R`` of ``Command[R]`` (set by :func:`_command`).
    reply_type: ClassVar[type[object]]
    #: How long carrying the command out may take, for a command that may take longer
    #: than a tick: the one figure the control process (how long it waits for the loop)
    #: and its clients (how long they wait for the reply) both use. None: applied at the
    #: next tick boundary, within milliseconds (:data:`DEFAULT_COMMAND_TIMEOUT_S` on the
    #: loop's side, the client's own timeout on the other).
    timeout_s: ClassVar[float | None] = None
    #: Answered at once, even while a slow command (an episode being written out, a
    #: robot's error recovery) is still being served: the e-stop, disengaging and the
    #: status must never wait behind one (``control.ipc.CommandServer``; the web app
    #: sends them over a connection of their own, ``app.web.supervisor``).
    urgent: ClassVar[bool] = False

    def to_wire(self) -> dict[str, object]:
        return {"command": self.command, "args": to_wire(self)}

    def decode_reply(self, data: object) -> R:
        """The control process's answer to this command as its typed reply."""
        decoded = _decode_fields(type(self).reply_type, data, f"reply to {self.command!r}")
        return cast(R, decoded)


#: How long the control process waits for the loop to apply a command that declares no
#: time of its own (the loop applies commands at its next tick boundary).
DEFAULT_COMMAND_TIMEOUT_S = 2.0


def command_timeout_s(command: Command[object] | type[Command[object]]) -> float:
    """How long the control process gives ``command`` (:attr:`Command.timeout_s`)."""
    declared = command.timeout_s
    return DEFAULT_COMMAND_TIMEOUT_S if declared is None else float(declared)


#: Every command, by its wire name (filled by :func:`_command`).
COMMANDS: dict[str, type[Command[object]]] = {}

C = TypeVar("C", bound=type[Command[object]])


def _command(cls: C) -> C:
    """Register ``cls`` under its wire name; its reply type is the ``R`` of its base."""
    for base in getattr(cls, "__orig_bases__", ()):
        if get_origin(base) is Command:
            (cls.reply_type,) = get_args(base)
            break
    else:
        raise TypeError(f"{cls.__name__} must derive from Command[ReplyType]")
    COMMANDS[cls.command] = cls
    return cls


@_command
@dataclass(frozen=True)
class Status(Command[ControlStatus]):
    """The loop's and the process's state (answered with a :class:`ControlStatus`)."""

    command: ClassVar[str] = "status"
    urgent: ClassVar[bool] = True


@_command
@dataclass(frozen=True)
class Engage(Command[Engagement]):
    """Start teleoperation (refused unless leader and follower are aligned)."""

    command: ClassVar[str] = "engage"


@_command
@dataclass(frozen=True)
class Disengage(Command[Engagement]):
    command: ClassVar[str] = "disengage"
    urgent: ClassVar[bool] = True


@_command
@dataclass(frozen=True)
class Estop(Command[EstopLatch]):
    """Latch the software e-stop: follower held, leader limp, until ``clear_estop``."""

    command: ClassVar[str] = "estop"
    urgent: ClassVar[bool] = True


@_command
@dataclass(frozen=True)
class ClearEstop(Command[EstopLatch]):
    command: ClassVar[str] = "clear_estop"


@_command
@dataclass(frozen=True)
class Recover(Command[Recovery]):
    """After a robot fault, once the operator says the robot is safe: the robot's own
    error recovery, then the loop's fault cleared (``engage`` is allowed again)."""

    command: ClassVar[str] = "recover"
    #: libfranka's error recovery takes from a fraction of a second to a few seconds.
    timeout_s: ClassVar[float] = 30.0


@_command
@dataclass(frozen=True)
class SetController(Command[ControllerReply]):
    """Switch the feedback law (``none``, ``fp``, ...; control/feedback/laws.py)."""

    command: ClassVar[str] = "set_controller"
    name: str


@_command
@dataclass(frozen=True)
class SetKf(Command[GainReply]):
    """Set the force-feedback gain ``k_f`` (bounded by the loop's configuration)."""

    command: ClassVar[str] = "set_kf"
    k_f: float


@_command
@dataclass(frozen=True)
class SetCompensation(Command[CompensationReply]):
    """Leader compensation (gravity, friction, joint-limit barriers; issue 17) on or off."""

    command: ClassVar[str] = "set_compensation"
    on: bool


@_command
@dataclass(frozen=True)
class SetHandTarget(Command[HandTargetReply]):
    """Where the simulated operator's hand pulls the virtual GELLO (simulation only)."""

    command: ClassVar[str] = "set_hand_target"
    q_rad: list[float]
    gripper: float


@_command
@dataclass(frozen=True)
class ResetTask(Command[TaskReset]):
    """Reset the simulated task's objects (``seed`` None: the next seed)."""

    command: ClassVar[str] = "reset_task"
    seed: int | None = None


@_command
@dataclass(frozen=True)
class StartEpisode(Command[EpisodeOpened]):
    """Start recording into ``out_dir`` (inside the data directory) with ``metadata``."""

    command: ClassVar[str] = "start_episode"
    out_dir: str
    metadata: dict[str, object] = field(default_factory=dict)


@_command
@dataclass(frozen=True)
class StopEpisode(Command[EpisodeWritten]):
    """Finish the episode; ``success`` None lets a simulated task judge itself."""

    command: ClassVar[str] = "stop_episode"
    #: Finishing writes the episode out: trim, metadata, digests of every image, fsync.
    timeout_s: ClassVar[float] = 10.0
    success: bool | None = None


@_command
@dataclass(frozen=True)
class DiscardEpisode(Command[EpisodeDiscarded]):
    command: ClassVar[str] = "discard_episode"


@_command
@dataclass(frozen=True)
class Shutdown(Command[Stopping]):
    """Stop the control process at the next tick boundary (leader limp, episode dropped)."""

    command: ClassVar[str] = "shutdown"


def decode_command(message: object) -> Command[object]:
    """A request map (``{"command": name, "args": {...}}``) as its typed command."""
    if not isinstance(message, dict):
        raise MessageError("a request must be a map")
    name = message.get("command")
    if name not in COMMANDS:
        raise MessageError(f"unknown command {name!r}; known: {sorted(COMMANDS)}")
    args = message.get("args")
    return _decode_fields(COMMANDS[name], {} if args is None else args, name)


# -- telemetry -----------------------------------------------------------------------


def _finite_or_none(value: object) -> object:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


@dataclass(frozen=True)
class Telemetry:
    """One tick of the loop as published on the telemetry socket."""

    t_s: float
    tick: int
    q_leader: list[float]
    gripper_leader: float
    q_follower: list[float]
    gripper_follower: float
    q_target: list[float]
    tau_ext: list[float]
    """(7,) the follower's estimated external torque (Nm), Franka's sign convention."""
    tau_ext_true: list[float] | None
    """(7,) the exact contact torque; simulation only."""
    leader_goal_current_ma: list[float]
    """(8,) goal current this tick wrote to each leader servo (mA)."""
    leader_present_current_ma: list[float]
    tau_leader: list[float]
    engaged: bool
    estop: bool
    fault: str | None
    controller: str
    k_f: float
    overruns: int
    bus_errors: int
    stage_us: dict[str, float]
    measured_rate_hz: float
    recording: bool
    episode_steps: int
    task: str | None
    hand_target: list[float] | None = None
    """Where the simulated operator's hand pulls (simulation only)."""
    object_qpos: list[float] | None = None
    """The whole MuJoCo ``qpos`` (simulation only): the viewer replays it on its own copy
    of the model, which shows the task objects without a per-task schema."""

    #: What the operator page's plots and status bar use (``/ws/telemetry``).
    PLOT_FIELDS: ClassVar[tuple[str, ...]] = (
        "t_s", "tick", "tau_ext", "leader_goal_current_ma", "q_leader", "q_follower",
        "engaged", "estop", "controller", "k_f", "measured_rate_hz", "overruns",
        "bus_errors", "fault", "recording",
    )  # fmt: skip

    @classmethod
    def from_wire(cls, data: object) -> Telemetry:
        return _decode_fields(cls, data, "telemetry")

    def to_wire(self) -> dict[str, object]:
        return to_wire(self)

    def plot_view(self) -> dict[str, object]:
        """The fields of :attr:`PLOT_FIELDS`, as plain values for JSON: a non-finite
        number (a robot's NaN torque estimate) is null, since a browser's ``JSON.parse``
        refuses NaN and the operator page would stop updating while saying "live"."""
        wire = self.to_wire()
        return {name: _finite_or_none(wire[name]) for name in self.PLOT_FIELDS}


assert set(Telemetry.PLOT_FIELDS) <= {f.name for f in dataclasses.fields(Telemetry)}
