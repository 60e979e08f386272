"""Print the cost of one 1 ms physics step of the simulated Panda (impedance + observer).

Usage: python benchmarks/sim_step.py [--seconds 5] [--contact]

Each step is timed on its own (MuJoCo step, the impedance law, the Pinocchio momentum
observer, noise and the ground-truth contact torque); p50/p99 are per step, and the
real-time factor is simulated time over wall time for the whole run.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from gelloforce.control.follower.panda_constants import HOME_Q_RAD
from gelloforce.sim.panda_scene import ROBOT_BASE_POS, add_fixed_block
from gelloforce.sim.sim_follower import SimFollowerConfig, SimPandaFollower


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated time")
    parser.add_argument(
        "--contact", action="store_true", help="press the hand on a block (contact active)"
    )
    args = parser.parse_args()
    if args.seconds <= 0:
        parser.error("--seconds must be > 0")

    extras = ()
    if args.contact:
        top_z = ROBOT_BASE_POS[2] + 0.437
        extras = (
            lambda spec: add_fixed_block(spec, [0.307, 0, top_z - 0.05], [0.06] * 2 + [0.05]),
        )
    follower = SimPandaFollower(SimFollowerConfig(scene_extras=extras))
    n_steps = int(round(args.seconds / 0.001))
    step_ns = np.empty(n_steps)
    rng = np.random.default_rng(0)
    target = HOME_Q_RAD.copy()
    if args.contact:
        target[1] += 0.15  # shoulder forward: presses the hand onto the block
    wall0 = time.perf_counter()
    for i in range(n_steps):
        if i % 20 == 0:  # a 50 Hz command, as the control loop sends
            jitter = 0.0 if args.contact else 0.02 * rng.standard_normal(7)
            follower.command(target + jitter, 0.0)
        t0 = time.perf_counter_ns()
        follower.advance(0.001)
        step_ns[i] = time.perf_counter_ns() - t0
    wall_s = time.perf_counter() - wall0
    p50, p99 = np.percentile(step_ns / 1e3, [50, 99])
    print(f"steps: {n_steps}  contacts at end: {follower.data.ncon}")
    print(f"one 1 ms step (impedance + observer): p50 {p50:.1f} us, p99 {p99:.1f} us")
    print(f"real-time factor: {args.seconds / wall_s:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
