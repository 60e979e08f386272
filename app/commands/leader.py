"""`gelloforce doctor` and `gelloforce calibrate`: set up a GELLO (or a virtual one)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from gelloforce.app.cli import CommandError
from gelloforce.app.commands.options import add_baud_argument

if TYPE_CHECKING:
    from gelloforce.control.dynamixel.bus import DynamixelBus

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
  # then identify the leader's masses (GELLO moves itself through 12 poses; hands off):
  gelloforce calibrate --port /dev/ttyUSB0 --dynamics --calibration gello.toml
"""


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise CommandError(f"{what} must be {n} comma-separated numbers, got {text!r}") from None
    if len(values) != n:
        raise CommandError(f"{what} needs {n} values, got {len(values)}")
    return values


def _open_bus(args: argparse.Namespace) -> DynamixelBus:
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


def calibrate_dynamics(
    args: argparse.Namespace, wait: Callable[[float], None] | None = None
) -> int:
    """Hold poses in position mode, read the currents, fit the masses, store them.

    ``wait(seconds)`` lets the leader move and settle: ``time.sleep`` on a real GELLO; a
    test passes the virtual GELLO's ``step`` so that simulated seconds cost no wall time.
    """
    import dataclasses
    import time

    import numpy as np

    from gelloforce.control.calibration import GelloCalibration
    from gelloforce.control.calibration_file import MAX_LINK_COM_M, MAX_LINK_MASS_KG
    from gelloforce.control.dynamixel.errors import DynamixelError
    from gelloforce.control.leader import GelloLeader
    from gelloforce.control.leader_identification import identification_poses, identify_leader
    from gelloforce.control.leader_model import LeaderModel

    if not args.calibration:
        raise CommandError("--dynamics needs --calibration (the file `gelloforce calibrate` wrote)")
    if args.poses < 2:
        raise CommandError(f"--poses must be at least 2, got {args.poses}")
    try:
        calibration = GelloCalibration.load(args.calibration)
    except (FileNotFoundError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    if sys.stdin.isatty():
        input("GELLO will move itself through a few poses. Hands off, then press Enter... ")
    model = LeaderModel()
    poses = identification_poses(model, n=args.poses)
    with _open_bus(args) as bus:
        leader = GelloLeader(bus, calibration)
        try:
            leader.connect()
            result = identify_leader(
                leader,
                wait or time.sleep,
                model,
                poses,
                progress=lambda i, n: print(f"pose {i}/{n} held", flush=True),
            )
        except (DynamixelError, ValueError) as exc:
            raise CommandError(str(exc)) from None
        finally:
            leader.disconnect()
    # A fit the calibration file would refuse to load (a non-positive or implausible mass,
    # a centre of mass metres away) means bad data: keep the old file.
    masses, com = result.link_masses_kg, result.link_com_m
    if np.any(masses <= 0) or masses.max() > MAX_LINK_MASS_KG or np.abs(com).max() > MAX_LINK_COM_M:
        raise CommandError(
            "the fit is not a physical arm (link masses "
            + ", ".join(f"{m:.4f}" for m in masses)
            + " kg); nothing written. Check power, the current limit and that nothing touched GELLO"
        )
    updated = dataclasses.replace(calibration, gravity_parameters=tuple(result.params.tolist()))
    path = updated.save(args.out or args.calibration)
    print(f"wrote {path}")
    # Gravity sees only combinations of the link masses (the base parameters): these are the
    # combination closest to the estimate, exact in the torques they give, not each link's.
    print(
        "link masses (kg; gravity-equivalent, see docs/control.md): "
        + ", ".join(f"{m:.4f}" for m in result.link_masses_kg)
    )
    print(
        f"holding-torque residual {1000 * result.residual_rms_nm:.1f} mNm rms "
        f"(estimate: {1000 * result.prior_residual_rms_nm:.1f}); rank {result.rank}"
    )
    return 0


def calibrate(args: argparse.Namespace) -> int:
    import numpy as np

    if args.dynamics:
        return calibrate_dynamics(args)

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
    path = calibration.save(args.out or "gello_calibration.toml")
    residual = np.abs(result.residuals_rad)
    print(f"wrote {path}")
    print("offsets (rad): " + ", ".join(f"{o:+.4f}" for o in result.offsets_rad))
    print(f"largest residual {residual.max():.3f} rad on joint {int(residual.argmax()) + 1}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0 or a pty")
        add_baud_argument(p)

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
    p.add_argument(
        "--out",
        default=None,
        help="calibration file to write (default gello_calibration.toml; with --dynamics, "
        "the --calibration file itself)",
    )
    p.add_argument(
        "--dynamics",
        action="store_true",
        help="identify the leader's masses (hold poses, read currents) into --calibration",
    )
    p.add_argument("--calibration", help="with --dynamics: the calibration file to extend")
    p.add_argument("--poses", type=int, default=12, help="with --dynamics: poses to hold")
    p.set_defaults(func=calibrate)
