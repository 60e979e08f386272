"""Run franka-sim on loopback with the mesh-less FR3 and the FCI's limit checks on.

Runs under franka-sim's own virtual environment (franka-sim pins numpy 1.26 and
mujoco < 3.3, which gelloforce's cannot), so it imports nothing from gelloforce::

    .venv-franka-sim/bin/python tools/fr3_sim/serve.py

franka-sim binds every interface unless told otherwise; this binds ``--host``
(127.0.0.1 by default) only, so a test robot is never reachable from the network.
libfranka always connects to TCP port 1337 (and the gripper to 1338), so one
server per address at a time. It prints ``franka-sim ready on HOST:PORT`` once it
accepts clients, and stops cleanly on SIGTERM or SIGINT.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import time
from pathlib import Path

MODEL = Path(__file__).resolve().with_name("fr3_meshless.xml")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=1337, help="libfranka only uses 1337")
    parser.add_argument("--no-gripper", action="store_true")
    parser.add_argument(
        "--no-comm-constraints",
        action="store_true",
        help="do not abort a motion after 20 lost command cycles (the real FCI does)",
    )
    parser.add_argument("--log-level", default="WARNING")
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=args.log_level, format="franka-sim %(levelname)s %(name)s: %(message)s"
    )
    # Read by franka-sim's model loader; without it, it would download meshes.
    os.environ["FR3_MJCF"] = str(MODEL)

    from franka_sim import FrankaSimServer

    server = FrankaSimServer(
        host=args.host,
        port=args.port,
        enable_gripper=not args.no_gripper,
        enforce_motion_limits=True,
        enforce_comm_constraints=not args.no_comm_constraints,
    )

    def stop(*_: object) -> None:
        # stop() from a helper thread: it joins threads the signal may have interrupted.
        threading.Thread(target=server.stop, daemon=True).start()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)

    def announce() -> None:
        # start() binds, builds the physics and then blocks in the simulation loop.
        while server.server_socket is None or getattr(server.physics_sim, "data", None) is None:
            time.sleep(0.02)
        print(f"franka-sim ready on {args.host}:{args.port}", flush=True)

    threading.Thread(target=announce, daemon=True).start()
    try:
        server.start()
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
