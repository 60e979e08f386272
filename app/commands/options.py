"""Option parsers shared by several sub-commands."""

from __future__ import annotations

from typing import Any

from gelloforce.app.cli import CommandError


def parse_cameras(text: str | None) -> dict[str, tuple[int, int]]:
    """``"wrist:96x128,scene:96x128"`` -> {"wrist": (96, 128), "scene": (96, 128)}."""
    if not text:
        return {}
    cameras = {}
    for item in text.split(","):
        name, _, size = item.partition(":")
        h, _, w = (size or "96x128").partition("x")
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


#: ``--leader-thread`` values.
LEADER_THREAD_CHOICES = ("auto", "on", "off")
#: ``--leader-thread auto`` puts the bus on its own thread above this loop rate (Hz). At
#: the paper's 50 Hz the round trip is 2-5% of the period and a synchronous read costs
#: nothing in age; at 500 Hz its tail is what misses ticks (``benchmarks/loop_rate.py``).
LEADER_THREAD_AUTO_ABOVE_HZ = 100.0


def use_leader_thread(choice: str, rate_hz: float) -> bool:
    """Whether the GELLO's bus goes on a thread of its own (``--leader-thread``)."""
    if choice not in LEADER_THREAD_CHOICES:
        raise CommandError(
            f"--leader-thread must be one of {LEADER_THREAD_CHOICES}, got {choice!r}"
        )
    return choice == "on" or (choice == "auto" and rate_hz > LEADER_THREAD_AUTO_ABOVE_HZ)


LEADER_THREAD_HELP = (
    "real rig: run the GELLO's bus transactions on a thread of their own, overlapped with "
    "the loop's sleep (the leader state is then up to one period older); auto: above "
    "100 Hz (default)"
)

CAMERA_SOURCE_HELP = (
    "real rig: the device of each recorded camera, e.g. wrist=/dev/video0,scene=/dev/video2 "
    "(a V4L2 path, an index, a stream URL or a video file)"
)


def hardware_rig_from_args(args: Any, cameras: dict[str, tuple[int, int]]) -> Any:
    """The real rig from the shared flags (--leader-port, --calibration, --follower,
    --robot, --camera-source) of `record` and `control`."""
    from gelloforce.control.hardware_rig import build_hardware_rig

    return build_hardware_rig(
        args.leader_port,
        args.calibration,
        args.follower,
        args.robot,
        camera_sources=real_camera_sources(cameras, args.camera_source),
        follower_options=(
            {"state_timeout_s": args.robot_timeout_s}
            if getattr(args, "robot_timeout_s", None) is not None
            else None
        ),
        leader_thread=use_leader_thread(
            getattr(args, "leader_thread", "auto"), float(getattr(args, "rate_hz", 50.0))
        ),
    )
