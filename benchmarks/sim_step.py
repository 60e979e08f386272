"""Print the cost of one 1 ms physics step of the simulated Panda (impedance + observer).

Usage: python benchmarks/sim_step.py [--seconds 5] [--contact] [--steps-per-tick 1]

Each ``advance`` call (one control tick of ``--steps-per-tick`` physics steps) is timed
on its own; p50/p99 are per step (the tick's time over its steps), and the real-time
factor is simulated time over wall time for the whole run. Then a second run with timers
around the parts of a step prints their mean cost per step where they run (timed alone
they look cheaper: mj_step evicts the others from the caches): the estimator's rigid-body
terms (Pinocchio), the observer's integration, the estimate noise, ``mj_step`` and the
exact contact torque (both once per tick); the rest of a step (impedance law, set-point
ramp, Python, the timers themselves) is the difference. ``time_physics_steps`` is what benchmarks/sim_speed_compare.py times too.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from gelloforce.control.follower.panda_constants import HOME_Q_RAD
from gelloforce.sim.panda_scene import ROBOT_BASE_POS, add_fixed_block
from gelloforce.sim.sim_follower import SimFollowerConfig, SimPandaFollower


def contact_follower(contact: bool) -> SimPandaFollower:
    """The default follower; with ``contact`` a fixed block just under the hand."""
    extras = ()
    if contact:
        top_z = ROBOT_BASE_POS[2] + 0.437
        extras = (
            lambda spec: add_fixed_block(spec, [0.307, 0, top_z - 0.05], [0.06] * 2 + [0.05]),
        )
    return SimPandaFollower(SimFollowerConfig(scene_extras=extras))


def time_physics_steps(
    follower: SimPandaFollower, seconds: float, contact: bool, steps_per_tick: int = 1
) -> tuple[np.ndarray, float]:
    """Run ``seconds`` of simulated time in ticks of ``steps_per_tick`` 1 ms steps, with
    a new command every 20 ms (a 50 Hz control loop); returns each tick's wall time per
    step (s) and the whole run's wall time (s). Uses only the Follower API, so it times
    any version of ``SimPandaFollower``."""
    n_ticks = int(round(seconds / (0.001 * steps_per_tick)))
    per_step_s = np.empty(n_ticks)
    rng = np.random.default_rng(0)
    target = HOME_Q_RAD.copy()
    if contact:
        target[1] += 0.15  # shoulder forward: presses the hand onto the block
    command_every = max(1, 20 // steps_per_tick)
    wall0 = time.perf_counter()
    for i in range(n_ticks):
        if i % command_every == 0:
            jitter = 0.0 if contact else 0.02 * rng.standard_normal(7)
            follower.command(target + jitter, 0.0)
        t0 = time.perf_counter()
        follower.advance(0.001 * steps_per_tick)
        per_step_s[i] = (time.perf_counter() - t0) / steps_per_tick
    return per_step_s, time.perf_counter() - wall0


def _timed(fn: Callable[..., Any], totals: dict[str, float], name: str) -> Callable[..., Any]:
    """``fn`` that adds its wall time to ``totals[name]``."""

    def timed(*args: Any) -> Any:
        t0 = time.perf_counter()
        out = fn(*args)
        totals[name] += time.perf_counter() - t0
        return out

    return timed


def step_parts_us(
    follower: SimPandaFollower, seconds: float, contact: bool, steps_per_tick: int
) -> dict[str, float]:
    """Mean cost per step of each part, timed where it runs (a second, instrumented run):
    the parts are wrapped with timers, the rest of the step is the difference."""
    totals = dict.fromkeys(PARTS, 0.0)
    observer, noise = follower.observer, follower._noise
    patches = {
        (observer, "terms"): PARTS[0],
        (observer, "integrate"): PARTS[1],
        (noise, "sample"): PARTS[2],
        (mujoco, "mj_step"): PARTS[3],
        (follower, "_contact_torque_on_arm"): PARTS[4],
    }
    originals = {key: getattr(*key) for key in patches}
    for (owner, attr), name in patches.items():
        setattr(owner, attr, _timed(originals[(owner, attr)], totals, name))
    try:
        per_step_s, _ = time_physics_steps(follower, seconds, contact, steps_per_tick)
    finally:
        for (owner, attr), original in originals.items():
            setattr(owner, attr, original)
    n_steps = len(per_step_s) * steps_per_tick
    parts = {name: total / n_steps * 1e6 for name, total in totals.items()}
    parts[REST] = float(np.mean(per_step_s)) * 1e6 - sum(parts.values())
    return parts


PARTS = (
    "rigid-body terms (Pinocchio M dq, C^T dq, g)",
    "observer integration",
    "estimate noise",
    "mj_step",
    "exact contact torque",
)
REST = "the rest (impedance law, set-point ramp, Python)"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated time")
    parser.add_argument(
        "--contact", action="store_true", help="press the hand on a block (contact active)"
    )
    parser.add_argument(
        "--steps-per-tick",
        type=int,
        default=1,
        help="physics steps per advance() call: 1 (a 1 kHz loop, default) or 20 (50 Hz)",
    )
    args = parser.parse_args()
    if args.seconds <= 0:
        parser.error("--seconds must be > 0")
    if not 1 <= args.steps_per_tick <= 20:
        parser.error("--steps-per-tick must be in 1..20")

    follower = contact_follower(args.contact)
    per_step_s, wall_s = time_physics_steps(
        follower, args.seconds, args.contact, args.steps_per_tick
    )
    p50, p99 = np.percentile(per_step_s * 1e6, [50, 99])
    print(
        f"ticks: {len(per_step_s)} of {args.steps_per_tick} step(s)  "
        f"contacts at end: {follower.data.ncon}"
    )
    print(f"one 1 ms step (impedance + observer): p50 {p50:.1f} us, p99 {p99:.1f} us")
    print(f"real-time factor: {args.seconds / wall_s:.1f}x")
    parts = step_parts_us(follower, args.seconds, args.contact, args.steps_per_tick)
    print("mean per step, each part timed where it runs (a second run, with timers):")
    for name, us in parts.items():
        print(f"    {name:<50} {us:6.1f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
