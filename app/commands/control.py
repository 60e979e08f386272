"""`gelloforce control`: run the teleoperation loop in its own process, served over ZeroMQ."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from gelloforce.app.cli import CommandError
from gelloforce.app.commands.options import (
    CAMERA_SOURCE_HELP,
    add_baud_argument,
    add_endpoint_arguments,
    add_follower_argument,
    add_loop_arguments,
    add_realtime_arguments,
    hardware_rig_from_args,
    parse_cameras,
    use_realtime_setup,
)

if TYPE_CHECKING:
    from gelloforce.control.rig import Rig

EXAMPLE = """example:
  gelloforce control --sim --task nut_assembly            # virtual GELLO + MuJoCo Panda
  gelloforce control --leader-port /dev/ttyUSB0 --calibration gello.toml \\
      --follower panda --robot 172.16.0.2                  # real GELLO + Panda
  # then, from Python:
  #   from control.ipc import ControlClient, ControlEndpoints
  #   ControlClient(ControlEndpoints(keys_dir="data/control_keys")).status()
"""


def run(args: argparse.Namespace) -> int:
    from gelloforce.control.cameras import CameraError
    from gelloforce.control.dynamixel.errors import DynamixelError
    from gelloforce.control.follower.base import FollowerError
    from gelloforce.control.ipc import ControlEndpoints
    from gelloforce.control.ipc_auth import KEYS_DIRNAME
    from gelloforce.control.loop import LoopConfig
    from gelloforce.control.process import ControlProcess, ControlProcessConfig
    from gelloforce.control.recorder import RecordingConfig

    cameras = parse_cameras(args.cameras)
    try:
        loop_config = LoopConfig(
            rate_hz=args.rate_hz,
            controller=args.controller,
            k_f=args.k_f,
            passivity_guard=not args.no_passivity_guard,
            compensation=args.compensation,
        )
        config = ControlProcessConfig(
            endpoints=ControlEndpoints(
                command=args.command_endpoint,
                telemetry=args.telemetry_endpoint,
                keys_dir=args.keys_dir or str(Path(args.data_dir) / KEYS_DIRNAME),
            ),
            loop=loop_config,
            clock=args.clock,
            telemetry_every=args.telemetry_every,
            data_dir=Path(args.data_dir),
            recording=RecordingConfig(cameras=cameras),
            realtime_setup=use_realtime_setup(
                args.realtime_setup, args.rate_hz, real_rig=not args.sim
            ),
            cpu_latency=args.cpu_latency,
        )
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    if args.leader_gravity and not args.sim:
        raise CommandError("--leader-gravity is for the simulated rig (--sim); a real GELLO has it")
    if args.camera_source and args.sim:
        raise CommandError("--camera-source is for the real rig; --sim renders its cameras")
    if args.leader_bus != "auto" and args.sim:
        raise CommandError(
            "--leader-bus is for the real rig; --sim's GELLO is in the loop's process"
        )
    rig: Rig
    try:
        if args.sim:
            from gelloforce.sim.leader_dynamics import LeaderDynamicsConfig
            from gelloforce.sim.rig import SimRigConfig, build_sim_rig

            dynamics = LeaderDynamicsConfig() if args.leader_gravity else None
            rig = build_sim_rig(
                SimRigConfig(task=args.task, seed=args.seed, leader_dynamics=dynamics)
            )
        else:
            if not (args.leader_port and args.calibration and args.robot):
                raise CommandError("without --sim, give --leader-port, --calibration and --robot")
            rig = hardware_rig_from_args(args, cameras)
    except (DynamixelError, FollowerError, CameraError, FileNotFoundError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    except KeyError as exc:  # sim.tasks.UnknownTaskError: an unknown --task, named
        raise CommandError(str(exc.args[0]) if exc.args else str(exc)) from None
    import zmq

    try:
        process = ControlProcess(rig, config, task_name=args.task, sim=args.sim)
    except zmq.ZMQError as exc:
        rig.close()
        raise CommandError(_endpoint_problem(exc, args)) from None
    process.install_signal_handlers()

    def ready() -> None:
        print(
            f"control ready: commands {args.command_endpoint}, telemetry {args.telemetry_endpoint}, "
            f"{args.rate_hz:g} Hz {args.clock}"
            + (" (real-time set-up)" if config.realtime_setup and args.clock == "realtime" else ""),
            flush=True,
        )

    try:
        process.run(max_ticks=args.max_ticks, ready=ready)
    except zmq.ZMQError as exc:  # the command socket binds when the process starts
        raise CommandError(_endpoint_problem(exc, args)) from None
    print("control stopped", flush=True)
    sys.stdout.flush()
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from gelloforce.control.cameras import DEFAULT_CAMERA_HW, DEFAULT_CAMERA_SPEC
    from gelloforce.control.follower.pylibfranka_follower import (
        STALE_AFTER_S as FR3_STALE_AFTER_S,
    )

    p = sub.add_parser(
        "control",
        help="run the force-feedback teleoperation loop (simulated or real rig)",
        epilog=EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--sim", action="store_true", help="virtual GELLO + MuJoCo Panda")
    p.add_argument("--task", default="nut_assembly", help="task scene (sim) or label (real)")
    p.add_argument("--seed", type=int, default=0)
    add_loop_arguments(p)
    p.add_argument("--clock", choices=["realtime", "stepped"], default="realtime")
    p.add_argument("--no-passivity-guard", action="store_true")
    p.add_argument(
        "--compensation",
        action="store_true",
        help="start with leader compensation on (gravity, friction, joint-limit barriers; "
        "uses the calibration's [dynamics] when present); set_compensation switches it",
    )
    p.add_argument(
        "--leader-gravity",
        action="store_true",
        help="with --sim: the virtual GELLO's arm has mass, gravity and stiction "
        "(sim/leader_dynamics.py), so compensation has something to undo",
    )
    add_endpoint_arguments(p)
    p.add_argument(
        "--keys-dir",
        help="CURVE keys of the command channel, written 0600 at start "
        "(default <data-dir>/control_keys); only their holder may send commands",
    )
    p.add_argument("--telemetry-every", type=int, default=1, help="publish every N ticks")
    p.add_argument("--data-dir", default="data")
    p.add_argument(
        "--cameras",
        help=f"record cameras, e.g. {DEFAULT_CAMERA_SPEC} (a bare name: "
        f"{DEFAULT_CAMERA_HW[0]}x{DEFAULT_CAMERA_HW[1]}; default: none)",
    )
    p.add_argument("--leader-port", help="GELLO serial device (real rig)")
    add_baud_argument(p, what="GELLO bus speed (real rig)")
    p.add_argument("--calibration", help="GELLO calibration file (real rig)")
    add_follower_argument(p)
    p.add_argument("--robot", help="robot address (real rig)")
    p.add_argument(
        "--robot-timeout-s",
        type=float,
        help="FR3: robot state older than this is a lost robot (default "
        f"{FR3_STALE_AFTER_S:g}; longer only for franka-sim on a loaded machine)",
    )
    p.add_argument("--camera-source", help=CAMERA_SOURCE_HELP)
    add_realtime_arguments(p)
    p.add_argument("--max-ticks", type=int, default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def _endpoint_problem(exc: Exception, args: argparse.Namespace) -> str:
    """A socket that cannot bind, in words: usually another control process on it."""
    return (
        f"cannot open the control endpoints (commands {args.command_endpoint}, telemetry "
        f"{args.telemetry_endpoint}): {exc}. Another control process is probably running on "
        "them (`gelloforce serve` starts one); stop it, or give --command and --telemetry "
        "other addresses"
    )
