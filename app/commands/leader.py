"""`gelloforce doctor` and `gelloforce calibrate`: set up a GELLO (or a virtual one)."""

from __future__ import annotations

import argparse
import sys

from gelloforce.app.cli import CommandError

DOCTOR_EXAMPLE = """example:
  gelloforce doctor --port /dev/ttyUSB0
  gelloforce virtual-gello &   # prints /dev/pts/N
  gelloforce doctor --port /dev/pts/N --baud 57600
"""

CALIBRATE_EXAMPLE = """example:
  # hold GELLO in Franka's home pose, then:
  gelloforce calibrate --port /dev/ttyUSB0 --signs 1,-1,1,1,1,-1,1 --out gello.toml
  # detect the signs from a second pose (asks you to move the arm):
  gelloforce calibrate --port /dev/ttyUSB0 --detect-signs --pose-b 0.3,-0.5,0.3,-2.0,0.3,1.9,1.0
"""


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise CommandError(f"{what} must be {n} comma-separated numbers, got {text!r}") from None
    if len(values) != n:
        raise CommandError(f"{what} needs {n} values, got {len(values)}")
    return values


def _open_bus(args: argparse.Namespace):
    from gelloforce.control.dynamixel.bus import DynamixelBus
    from gelloforce.control.dynamixel.errors import DynamixelError

    try:
        return DynamixelBus.open(args.port, baud_rate=args.baud)
    except DynamixelError as exc:
        raise CommandError(str(exc)) from None


def doctor(args: argparse.Namespace) -> int:
    from gelloforce.control.doctor import diagnose

    with _open_bus(args) as bus:
        report = diagnose(bus, args.port, ids=list(range(1, args.max_id + 1)))
    print(report.render())
    return 0 if report.servos else 1


def calibrate(args: argparse.Namespace) -> int:
    import numpy as np

    from gelloforce.control.calibration import (
        PANDA_HOME_RAD,
        CalibrationError,
        GelloCalibration,
        detect_signs,
        solve_offsets,
    )
    from gelloforce.control.dynamixel.errors import DynamixelError
    from gelloforce.control.leader import GelloLeader

    pose = PANDA_HOME_RAD if args.pose == "home" else _floats(args.pose, 7, "--pose")
    template = GelloCalibration(gripper_id=args.gripper_id)
    with _open_bus(args) as bus:
        leader = GelloLeader(bus, template)
        try:
            for servo_id in template.all_ids:
                leader.models[servo_id] = bus.ping(servo_id)
            leader._load_units()
            theta, _, _ = leader.read_servo_angles()
            if args.detect_signs:
                if args.pose_b is None:
                    raise CommandError("--detect-signs needs --pose-b (the second known pose)")
                if not sys.stdin.isatty():
                    raise CommandError(
                        "--detect-signs asks you to move the arm; run it in a terminal"
                    )
                pose_b = _floats(args.pose_b, 7, "--pose-b")
                input("Move GELLO to the second pose (--pose-b), then press Enter... ")
                theta_b, _, _ = leader.read_servo_angles()
                signs = detect_signs(theta[:7], theta_b[:7], pose, pose_b)
                input("Move GELLO back to the first pose, then press Enter... ")
                theta, _, _ = leader.read_servo_angles()
            else:
                signs = tuple(int(s) for s in _floats(args.signs, 7, "--signs"))
            result = solve_offsets(theta[:7], signs, pose, args.tolerance, fine=args.fine)
            gripper_open = float(theta[7])
            if args.gripper_range:
                gripper_open, gripper_closed = _floats(args.gripper_range, 2, "--gripper-range")
            elif sys.stdin.isatty():
                input("Squeeze the gripper trigger fully, then press Enter... ")
                gripper_closed = float(leader.read_servo_angles()[0][7])
            else:
                gripper_closed = gripper_open + args.gripper_span
        except (CalibrationError, DynamixelError) as exc:
            raise CommandError(str(exc)) from None
    calibration = GelloCalibration(
        joint_signs=signs,
        joint_offsets_rad=result.offsets_rad,
        gripper_id=args.gripper_id,
        gripper_open_rad=gripper_open,
        gripper_closed_rad=gripper_closed,
        notes=f"calibrated on {args.port} in pose {args.pose}",
    )
    path = calibration.save(args.out)
    residual = np.abs(result.residuals_rad)
    print(f"wrote {path}")
    print("offsets (rad): " + ", ".join(f"{o:+.4f}" for o in result.offsets_rad))
    print(f"largest residual {residual.max():.3f} rad on joint {int(residual.argmax()) + 1}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0 or a pty")
        p.add_argument(
            "--baud", type=int, default=4_000_000, help="bus baud rate (default 4000000)"
        )

    p = sub.add_parser(
        "doctor",
        help="ping every servo and say how to set the bus up for fast operation",
        epilog=DOCTOR_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    common(p)
    p.add_argument("--max-id", type=int, default=8, help="scan IDs 1..N (default 8)")
    p.set_defaults(func=doctor)

    p = sub.add_parser(
        "calibrate",
        help="find GELLO's joint offsets with the arm held in a known pose",
        epilog=CALIBRATE_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    common(p)
    p.add_argument("--pose", default="home", help="'home' (Franka ready pose) or 7 angles in rad")
    p.add_argument("--signs", default="1,1,1,1,1,1,1", help="7 comma-separated +1/-1")
    p.add_argument("--detect-signs", action="store_true", help="detect signs from a second pose")
    p.add_argument("--pose-b", help="second known pose for --detect-signs (7 angles, rad)")
    p.add_argument("--tolerance", type=float, default=0.3, help="largest accepted pose error (rad)")
    p.add_argument("--fine", action="store_true", help="absorb the residual into the offsets")
    p.add_argument("--gripper-id", type=int, default=8)
    p.add_argument("--gripper-range", help="OPEN,CLOSED trigger angles (rad) instead of measuring")
    p.add_argument(
        "--gripper-span",
        type=float,
        default=0.8,
        help="closed = open + span when not interactive and no --gripper-range (rad)",
    )
    p.add_argument("--out", default="gello_calibration.toml", help="calibration file to write")
    p.set_defaults(func=calibrate)
