"""`gelloforce virtual-gello`: serve an emulated 8-servo GELLO on a pseudo-terminal."""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from typing import Any

EPILOG = """\
examples:
  gelloforce virtual-gello
  gelloforce virtual-gello --baud 57600 --seed 3
  gelloforce virtual-gello --offsets 0,1.5708,-3.1416,0,0,0,0,0 --signs 1,1,-1,1,1,1,1,1

It prints "virtual GELLO on /dev/pts/N (...)"; point any Dynamixel host at that path
(e.g. dynamixel_sdk.PortHandler("/dev/pts/N")). Ctrl-C or SIGTERM stops it.
"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "virtual-gello",
        help="emulate a GELLO leader (8 Dynamixels, Protocol 2.0) on a pty",
        description="Emulate a GELLO leader arm: 7 XL330-M288 joints and an XL330-M077 "
        "trigger answering Dynamixel Protocol 2.0 on a pseudo-terminal, with simulated "
        "arm physics and an operator hand holding it.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from gelloforce.app.commands.options import add_baud_argument

    add_baud_argument(parser, what="Baud Rate the servos are set to")
    parser.add_argument(
        "--offsets",
        type=_floats,
        default=None,
        help="8 planted joint offsets, rad, comma-separated",
    )
    parser.add_argument(
        "--signs", type=_signs, default=None, help="8 planted joint signs (+1/-1), comma-separated"
    )
    parser.add_argument(
        "--initial-q",
        type=_floats,
        default=None,
        help="8 initial joint angles (rad, 7 joints + trigger); default: Franka's home pose",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the fault-injection RNG")
    parser.add_argument(
        "--priority",
        type=int,
        default=None,
        help="SCHED_FIFO priority (1-99) of the responder thread, as a host's real-time "
        "loop would run (needs CAP_SYS_NICE; refused: a warning, normal priority)",
    )
    parser.add_argument(
        "--step-before-reply",
        action="store_true",
        help="step the arm's physics before answering a read too (the old behaviour: "
        "the step's cost is then in every read's latency; benchmarks/loop_rate.py's "
        "baseline)",
    )
    parser.set_defaults(func=run)


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if len(values) != 8 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(
            f"expected 8 finite numbers (7 joints + trigger), got {text!r}"
        )
    return values


def _signs(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated +1/-1, got {text!r}") from None
    if len(values) != 8 or any(v not in (1, -1) for v in values):
        raise argparse.ArgumentTypeError(f"expected 8 values, each +1 or -1, got {text!r}")
    return values


def run(args: argparse.Namespace) -> int:
    from gelloforce.app.cli import CommandError
    from gelloforce.sim.transports import PtyTransport
    from gelloforce.sim.virtual_gello import VirtualGello, VirtualGelloConfig

    overrides: dict[str, Any] = {"baud_rate_bps": args.baud, "seed": args.seed}
    if args.offsets is not None:
        overrides["joint_offsets_rad"] = args.offsets
    if args.signs is not None:
        overrides["joint_signs"] = args.signs
    if args.initial_q is not None:
        overrides["initial_q_rad"] = args.initial_q
    if args.priority is not None and not 1 <= args.priority <= 99:
        raise CommandError(f"--priority must be in 1..99, got {args.priority}")
    try:
        config = VirtualGelloConfig(**overrides)
    except ValueError as exc:
        raise CommandError(str(exc)) from None

    # A flag, not a threading.Event: the handler runs in the main thread, and Event.set()
    # there deadlocks when the signal lands while that thread is inside Event.wait()
    # holding the Event's lock (seen: SIGTERM ignored for good under load).
    stopping: list[int] = []
    previous = {
        sig: signal.signal(sig, lambda signum, _frame: stopping.append(signum))
        for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        with PtyTransport(
            VirtualGello(config),
            reply_first=not args.step_before_reply,
            realtime_priority=args.priority,
        ) as transport:
            ids = config.servo_ids
            print(
                f"virtual GELLO on {transport.device_path} "
                f"({len(ids)} servos, IDs {min(ids)}-{max(ids)}, {config.baud_rate_bps} bps)",
                flush=True,
            )
            while not stopping:
                time.sleep(0.2)  # a signal is seen within one sleep
                if not transport.running:
                    raise CommandError(f"the pty responder stopped: {transport.error!r}")
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print("virtual GELLO stopped", file=sys.stderr, flush=True)
    return 0
