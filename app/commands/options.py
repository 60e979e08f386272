"""Option parsers shared by several sub-commands."""

from __future__ import annotations

from typing import TYPE_CHECKING

from gelloforce.app.cli import CommandError
from gelloforce.control.realtime_setup import CPU_LATENCY_CHOICES  # checked there too

if TYPE_CHECKING:
    import argparse

    from gelloforce.control.hardware_rig import HardwareRig


def parse_cameras(text: str | None) -> dict[str, tuple[int, int]]:
    """``"wrist:96x128,scene:96x128"`` -> {"wrist": (96, 128), "scene": (96, 128)}; a
    bare name is recorded at :data:`~gelloforce.control.cameras.DEFAULT_CAMERA_HW`."""
    from gelloforce.control.cameras import DEFAULT_CAMERA_HW

    if not text:
        return {}
    cameras = {}
    default = "x".join(str(n) for n in DEFAULT_CAMERA_HW)
    for item in text.split(","):
        name, _, size = item.partition(":")
        h, _, w = (size or default).partition("x")
        try:
            cameras[name.strip()] = (int(h), int(w))
        except ValueError:
            raise CommandError(f"camera spec {item!r} must look like NAME:HxW") from None
    return cameras


def real_camera_sources(cameras: dict[str, tuple[int, int]], text: str | None) -> dict[str, str]:
    """``--camera-source`` for the real rig: every recorded camera needs a device."""
    from gelloforce.control.cameras import parse_camera_sources

    try:
        sources = parse_camera_sources(text)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    missing = sorted(set(cameras) - set(sources))
    if missing:
        raise CommandError(
            f"cameras {missing} have no device on the real rig; add "
            f"--camera-source {missing[0]}=/dev/videoN (one NAME=DEVICE per camera)"
        )
    unused = sorted(set(sources) - set(cameras))
    if unused:
        raise CommandError(f"--camera-source names {unused}, which --cameras does not record")
    return sources


#: ``--leader-bus`` values: where the GELLO's bus transactions run.
LEADER_BUS_CHOICES = ("auto", "tick", "thread", "process")
#: ``--leader-bus auto`` moves the bus into a process of its own above this loop rate
#: (Hz). At the paper's 50 Hz the round trip is 2-5% of the period and reading in the tick
#: costs nothing in age; at 500 Hz its tail, and the GIL a bus thread shares with the
#: loop, are what miss ticks (``benchmarks/loop_rate.py``).
FAST_LOOP_ABOVE_HZ = 100.0


def leader_bus_for(choice: str, rate_hz: float) -> str:
    """Where the GELLO's bus runs (``--leader-bus``): tick, thread or process."""
    if choice not in LEADER_BUS_CHOICES:
        raise CommandError(f"--leader-bus must be one of {LEADER_BUS_CHOICES}, got {choice!r}")
    if choice == "auto":
        return "process" if rate_hz > FAST_LOOP_ABOVE_HZ else "tick"
    return choice


LEADER_BUS_HELP = (
    "real rig: where the GELLO's bus transactions run: in the loop's tick, on a thread, or "
    "in a process of its own (thread/process: overlapped with the loop's sleep, the leader "
    "state up to one period older); auto: process above "
    f"{FAST_LOOP_ABOVE_HZ:g} Hz, else tick (default)"
)

#: ``--realtime-setup`` values.
REALTIME_SETUP_CHOICES = ("auto", "on", "off")


def use_realtime_setup(choice: str, rate_hz: float, real_rig: bool) -> bool:
    """Whether the loop asks for SCHED_FIFO and holds the CPU wake-up latency request."""
    if choice not in REALTIME_SETUP_CHOICES:
        raise CommandError(
            f"--realtime-setup must be one of {REALTIME_SETUP_CHOICES}, got {choice!r}"
        )
    return choice == "on" or (choice == "auto" and (real_rig or rate_hz > FAST_LOOP_ABOVE_HZ))


CPU_LATENCY_HELP = (
    "with the real-time set-up: hold the CPU wake-up latency request (idle CPUs poll "
    "instead of halting, so a sleeping loop and what it waits for wake at once), or leave "
    "the CPUs free to idle; auto: hold (default)"
)

REALTIME_SETUP_HELP = (
    "with the real-time clock: SCHED_FIFO for the loop (and the bus process) and the CPUs "
    "kept out of deep idle (/dev/cpu_dma_latency) while it runs, as libfranka asks of its "
    "host; best effort (without the privilege a warning, normal scheduling); auto: on a "
    f"real rig or above {FAST_LOOP_ABOVE_HZ:g} Hz (default)"
)

CAMERA_SOURCE_HELP = (
    "real rig: the device of each recorded camera, e.g. wrist=/dev/video0,scene=/dev/video2 "
    "(a V4L2 path, an index, a stream URL or a video file)"
)


def hardware_rig_from_args(
    args: argparse.Namespace, cameras: dict[str, tuple[int, int]]
) -> HardwareRig:
    """The real rig from the shared flags (--leader-port, --calibration, --follower,
    --robot, --camera-source) of `record` and `control`."""
    from gelloforce.control.dynamixel.constants import GELLO_BAUD_BPS
    from gelloforce.control.hardware_rig import build_hardware_rig
    from gelloforce.control.loop import LoopConfig
    from gelloforce.control.realtime_setup import BUS_PROCESS_PRIORITY

    rate_hz = float(getattr(args, "rate_hz", LoopConfig.rate_hz))
    return build_hardware_rig(
        args.leader_port,
        args.calibration,
        args.follower,
        args.robot,
        baud_rate=getattr(args, "baud", GELLO_BAUD_BPS),
        camera_sources=real_camera_sources(cameras, args.camera_source),
        follower_options=(
            {"state_timeout_s": args.robot_timeout_s}
            if getattr(args, "robot_timeout_s", None) is not None
            else None
        ),
        leader_bus=leader_bus_for(getattr(args, "leader_bus", "auto"), rate_hz),
        bus_priority=(
            BUS_PROCESS_PRIORITY
            if getattr(args, "clock", "realtime") == "realtime"
            and use_realtime_setup(
                getattr(args, "realtime_setup", "auto"),
                rate_hz,
                real_rig=True,
            )
            else None
        ),
    )


def add_baud_argument(parser: argparse.ArgumentParser, what: str = "GELLO bus speed") -> None:
    """``--baud``: one of the Dynamixel X-series rates, default
    :data:`~gelloforce.control.dynamixel.constants.GELLO_BAUD_BPS` (the same for the
    leader tools, the virtual GELLO and the real rig of `control` and `record`)."""
    from gelloforce.control.dynamixel.constants import BAUD_RATE_VALUE, GELLO_BAUD_BPS

    parser.add_argument(
        "--baud",
        type=int,
        default=GELLO_BAUD_BPS,
        choices=sorted(BAUD_RATE_VALUE),
        metavar="BPS",
        help=f"{what} (default %(default)s)",
    )


def add_follower_argument(parser: argparse.ArgumentParser) -> None:
    """``--follower``: its choices are the kinds in the follower registry
    (``control.follower.FOLLOWERS``), read when the parser is built."""
    from gelloforce.control.follower import DEFAULT_FOLLOWER, FOLLOWERS

    parser.add_argument(
        "--follower",
        default=DEFAULT_FOLLOWER,
        choices=sorted(FOLLOWERS),
        help=f"which real robot (default {DEFAULT_FOLLOWER})",
    )


def add_endpoint_arguments(parser: argparse.ArgumentParser) -> None:
    """``--command`` / ``--telemetry``: the control process's endpoints, defaulting to
    :class:`~gelloforce.control.ipc.ControlEndpoints`' (which ``serve`` also uses)."""
    from gelloforce.control.ipc import ControlEndpoints

    defaults = ControlEndpoints()
    parser.add_argument(
        "--command",
        dest="command_endpoint",
        default=defaults.command,
        help=f"command socket (REP) to bind (default {defaults.command})",
    )
    parser.add_argument(
        "--telemetry",
        dest="telemetry_endpoint",
        default=defaults.telemetry,
        help=f"telemetry socket (PUB) to bind (default {defaults.telemetry})",
    )


def _loop_default(name: str) -> object:
    """The default of one :class:`~gelloforce.control.loop.LoopConfig` field."""
    from dataclasses import MISSING, fields

    from gelloforce.control.loop import LoopConfig

    field = next(f for f in fields(LoopConfig) if f.name == name)
    assert field.default is not MISSING, name
    return field.default


def add_loop_arguments(parser: argparse.ArgumentParser, rate: bool = True) -> None:
    """``--controller``, ``--k-f`` (and ``--rate-hz``): choices from the law registry
    (``control.feedback.registry``), defaults from :class:`~gelloforce.control.loop.LoopConfig`,
    so that each is written once, where the loop reads it."""
    from gelloforce.control.feedback.registry import law_names, laws_help

    controller = _loop_default("controller")
    parser.add_argument(
        "--controller",
        default=controller,
        choices=law_names(),
        help=f"{laws_help()} (default {controller})",
    )
    k_f = _loop_default("k_f")
    parser.add_argument(
        "--k-f", type=float, default=k_f, help=f"force feedback gain (default {k_f})"
    )
    if rate:
        rate_hz = _loop_default("rate_hz")
        parser.add_argument(
            "--rate-hz", type=float, default=rate_hz, help=f"control rate (default {rate_hz:g})"
        )


def add_realtime_arguments(parser: argparse.ArgumentParser) -> None:
    """``--leader-bus``, ``--realtime-setup``, ``--cpu-latency``: the real rig's
    scheduling, the same for `control` and `record`."""
    parser.add_argument(
        "--leader-bus", choices=LEADER_BUS_CHOICES, default="auto", help=LEADER_BUS_HELP
    )
    parser.add_argument(
        "--realtime-setup", choices=REALTIME_SETUP_CHOICES, default="auto", help=REALTIME_SETUP_HELP
    )
    parser.add_argument(
        "--cpu-latency", choices=CPU_LATENCY_CHOICES, default="auto", help=CPU_LATENCY_HELP
    )
