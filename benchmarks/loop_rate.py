"""Control-loop speed: stepped and real-time rates, tick breakdown, contact latency, RTF.

Prints (issue #3 targets in brackets):
  * stepped mode on the in-process bus, loop at 1 kHz (one physics step per tick),
    ``--runs`` runs: highest sustainable rate = 1 / mean tick, tick p50/p99 (medians, p99
    with its range) and the per-stage breakdown [>= 1 kHz, tick p99 <= 1 ms];
  * real-time mode with the leader over a pty (virtual GELLO in its own process), at the
    first rate, ``--runs`` interleaved runs of each design, medians with their range:
    the baseline (the SDK's busy-polling read, the GELLO stepping its physics before each
    reply), the bus's bounded blocking read, the GELLO replying first, the bus on a
    thread, the bus in a process of its own, and that with the real-time set-up
    (SCHED_FIFO loop / bus process / GELLO responder, CPU wake-up latency held), which
    is what ``gelloforce control`` runs above 100 Hz; then a sweep of rates with that
    design: the highest whose median run holds (achieved >= 99.5% of target, <= 0.1% of
    ticks late) [>= 500 Hz, < 0.5% late];
  * contact-to-leader latency in ticks: from the first tick whose true contact torque
    exceeds 1 Nm to the first tick that commands leader torque [<= 2 ticks];
  * the simulation's real-time factor at the paper's 50 Hz in stepped mode;
  * leader compensation (issue 17): its cost per tick, with and without, in the same run
    (two loops on one rigid-body virtual GELLO, ticked alternately so machine load hits
    both alike). ``--compensation-only`` runs just this part;
  * with ``--franka-sim``: the 50 Hz loop with the FR3 adapter against franka-sim, the
    1 kHz robot loop in a thread (baseline) and in its own process, with the bus where
    each design puts it, ``--runs`` each (``benchmarks/fr3_rows.py``) [late < 0.5%,
    leader sync read p99 <= 2 ms].

    python benchmarks/loop_rate.py [--ticks 2000] [--realtime-hz 500 1000 2000] [--seconds 10]
        [--runs 3] [--franka-sim [--runs 3] | --only-franka-sim]
    python benchmarks/loop_rate.py --compensation-only --ticks 1000
"""

from __future__ import annotations

import os

# Before the first `import mujoco`: EGL renders offscreen on a headless machine.
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import contextlib
import gc
import time
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from tqdm import tqdm

from _common import percentiles_ms, virtual_gello_process
from gelloforce.control.calibration import PANDA_HOME_RAD
from gelloforce.control.clock import RealTimeClock, SteppedClock
from gelloforce.control.loop import LoopConfig, TeleopLoop
from gelloforce.control.realtime_setup import (
    BUS_PROCESS_PRIORITY,
    LOOP_PRIORITY,
    VIRTUAL_GELLO_PRIORITY,
)

HOME = np.array(PANDA_HOME_RAD)


def _loop(rig, rate_hz: float, clock=None, leader=None) -> TeleopLoop:
    return TeleopLoop(
        leader or rig.leader,
        rig.follower,
        LoopConfig(rate_hz=rate_hz, controller="fp", k_f=0.015),
        clock=clock or SteppedClock(rate_hz),
        simulated=rig.simulated if leader is None else [rig.follower],
        follower_jacobian=rig.follower_jacobian,
        leader_jacobian=rig.leader_jacobian,
    )


def stepped_once(rig, ticks: int) -> tuple[list[float], dict[str, list[float]]]:
    """One stepped run at 1 kHz: every tick's wall time and per-stage times."""
    rig.reset(0)
    loop = _loop(rig, 1000.0)
    for _ in range(100):
        loop.tick()
    loop.engage()
    # Timed tick by tick rather than through run(); do what run() does first: move the
    # set-up's objects out of the garbage collector's view (a full collection walking
    # them is a millisecond tick).
    gc.collect()
    gc.freeze()
    times: list[float] = []
    stages: dict[str, list[float]] = {}
    for k in range(ticks):
        rig.set_hand_target(HOME + 0.2 * np.sin(2 * np.pi * k / 2000), 0.0)
        t0 = time.perf_counter()
        sample = loop.tick()
        times.append(time.perf_counter() - t0)
        for name, value in sample.stage_s.items():
            stages.setdefault(name, []).append(value)
    return times, stages


def stepped(rig, ticks: int, runs: int) -> None:
    """Stepped clock, in-process bus, 1 kHz: ``runs`` runs, medians with their range."""
    rates, p50s, p99s = [], [], []
    stages: dict[str, list[float]] = {}
    for _ in range(runs):
        times, run_stages = stepped_once(rig, ticks)
        p50, p99 = percentiles_ms(times)
        rates.append(1 / np.mean(times))
        p50s.append(p50)
        p99s.append(p99)
        for name, values in run_stages.items():
            stages.setdefault(name, []).extend(values)
    p99 = np.array(p99s)
    print(
        f"stepped, in-process bus, 1 kHz loop ({runs} runs): max rate median "
        f"{np.median(rates):6.0f} Hz, tick p50 median {np.median(p50s):.3f} ms, p99 median "
        f"{np.median(p99):.3f} ms (range {p99.min():.3f}-{p99.max():.3f})  "
        "[>= 1000 Hz, p99 <= 1 ms]"
    )
    for name, values in stages.items():
        s50, s99 = percentiles_ms(values)
        print(f"    {name:<17} p50 {s50 * 1e3:7.1f} us  p99 {s99 * 1e3:7.1f} us (all runs)")


#: A real-time rate counts as sustained when at most this fraction of ticks is late.
SUSTAINED_MAX_LATE = 0.001


@dataclass(frozen=True)
class RealTimeDesign:
    """One way to run the real-time loop against the virtual GELLO process."""

    name: str
    read_block_s: float | None = None  # None: the bus's default bounded blocking read
    gello_args: tuple[str, ...] = ()
    leader_bus: str = "tick"  # tick, thread (control/threaded_leader.py), process
    #: SCHED_FIFO for the loop, the bus process and the GELLO's responder, and the CPU
    #: wake-up latency request held: ``--realtime-setup on`` (control/realtime_setup.py).
    realtime_setup: bool = False


#: ``gelloforce control``'s choice above 100 Hz (``--leader-bus auto --realtime-setup auto``).
DEFAULT_FAST_DESIGN = RealTimeDesign(
    "bus in its own process, real-time set-up (default)",
    leader_bus="process",
    realtime_setup=True,
)

#: The baseline (the SDK's read, physics stepped before each reply) and each change.
REALTIME_DESIGNS = (
    RealTimeDesign("SDK busy-poll read, step before reply", 0.0, ("--step-before-reply",)),
    RealTimeDesign("blocking read, step before reply", None, ("--step-before-reply",)),
    RealTimeDesign("blocking read, reply first"),
    RealTimeDesign("reply first, bus on its thread", leader_bus="thread"),
    RealTimeDesign("reply first, bus in its own process", leader_bus="process"),
    DEFAULT_FAST_DESIGN,
)


def realtime_pty(
    rig, rate_hz: float, seconds: float, design: RealTimeDesign, quiet: bool = False
) -> tuple[float, float]:
    """One real-time run over the pty; returns (achieved Hz, fraction of ticks late)."""
    from gelloforce.control.calibration import GelloCalibration, solve_offsets
    from gelloforce.control.dynamixel.bus import READ_BLOCK_S, DynamixelBus
    from gelloforce.control.leader import GelloLeader
    from gelloforce.control.leader_process import ProcessLeader
    from gelloforce.control.realtime_setup import CpuLatencyRequest, holds_cpu_latency
    from gelloforce.control.threaded_leader import ThreadedLeader

    block = READ_BLOCK_S if design.read_block_s is None else design.read_block_s
    realtime = design.realtime_setup
    gello_args = design.gello_args + (
        ("--priority", str(VIRTUAL_GELLO_PRIORITY)) if realtime else ()
    )
    with (
        virtual_gello_process(4_000_000, None, *gello_args) as path,
        DynamixelBus.open(path, 4_000_000, read_block_s=block) as bus,
        CpuLatencyRequest(0)
        if realtime and holds_cpu_latency(rate_hz)
        else contextlib.nullcontext(),
    ):
        leader = GelloLeader(bus, GelloCalibration())
        leader.connect()
        theta, _, _ = leader.read_servo_angles()
        # The virtual GELLO process starts at zero offsets in its own initial pose; calibrate.
        leader.calibration = GelloCalibration(
            joint_offsets_rad=solve_offsets(theta[:7], (1,) * 7, theta[:7]).offsets_rad
        )
        loop_leader: Any = leader
        if design.leader_bus == "thread":
            loop_leader = ThreadedLeader(leader)
            loop_leader.connect()  # the GELLO is connected: starts the bus thread
        elif design.leader_bus == "process":
            # The bus process opens the port itself: release it here first.
            leader.disconnect()
            bus.close()
            loop_leader = ProcessLeader(
                path,
                leader.calibration,
                read_block_s=block,
                realtime_priority=BUS_PROCESS_PRIORITY if realtime else None,
            )
            loop_leader.connect()
        clock = RealTimeClock(rate_hz, realtime_priority=LOOP_PRIORITY if realtime else None)
        loop = _loop(rig, rate_hz, clock=clock, leader=loop_leader)
        n = int(seconds * rate_hz)
        loop.run(lambda: False, max_ticks=n)
        # The clock's own time base: ticks over the time since its first deadline.
        achieved = n / clock.now()
        loop_leader.disconnect()
    late = clock.overruns / n
    if not quiet:
        print(
            f"real time, pty bus, {rate_hz:5.0f} Hz, {design.name}: achieved "
            f"{achieved:6.0f} Hz, late {clock.overruns:4d} of {n} ticks ({100 * late:.2f}%)"
        )
    return achieved, late


def realtime_compare(rig, rate_hz: float, seconds: float, runs: int) -> dict[str, list[float]]:
    """Every design ``runs`` times, interleaved (so a slow minute hits all of them alike)."""
    late: dict[str, list[float]] = {}
    for _ in tqdm(range(runs), desc=f"real time {rate_hz:.0f} Hz", unit="round", leave=False):
        for design in REALTIME_DESIGNS:
            rig.reset(0)
            _, fraction = realtime_pty(rig, rate_hz, seconds, design, quiet=True)
            late.setdefault(design.name, []).append(100 * fraction)
    for name, values in late.items():
        v = np.array(values)
        print(
            f"real time, pty bus, {rate_hz:.0f} Hz, {name:<52}: late median {np.median(v):.2f}% "
            f"(range {v.min():.2f}-{v.max():.2f}, {runs} runs)"
        )
    return late


def realtime_sweep(rig, rates_hz: list[float], seconds: float, runs: int) -> None:
    """Highest rate whose median run holds: achieved >= 99.5% of target, <= 0.1% late."""
    best = None
    for rate in rates_hz:
        results = []
        for _ in range(runs):
            rig.reset(0)
            results.append(realtime_pty(rig, rate, seconds, DEFAULT_FAST_DESIGN, quiet=True))
        achieved = float(np.median([a for a, _ in results]))
        late = np.array([100 * f for _, f in results])
        print(
            f"real time ({DEFAULT_FAST_DESIGN.name}), pty bus, {rate:5.0f} Hz: achieved median "
            f"{achieved:6.0f} Hz, late median {np.median(late):.2f}% "
            f"(range {late.min():.2f}-{late.max():.2f})"
        )
        if achieved >= 0.995 * rate and np.median(late) <= 100 * SUSTAINED_MAX_LATE:
            best = rate
        else:
            break
    verdict = f"{best:.0f} Hz" if best else "none of the rates tried"
    print(
        f"real time, pty bus: highest sustained rate {verdict} "
        f"(median of {runs}, <= {100 * SUSTAINED_MAX_LATE:.1f}% late)  [>= 500 Hz]"
    )


def contact_latency(ticks_rate_hz: float = 1000.0) -> None:
    from gelloforce.sim.panda_scene import add_fixed_block
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(
        SimRigConfig(
            task=None,
            scene_extras=(partial(add_fixed_block, pos=(0.31, 0, 1.165), size=(0.1, 0.1, 0.05)),),
        )
    )
    loop = _loop(rig, ticks_rate_hz)
    for _ in range(100):
        loop.tick()
    loop.engage()
    for _ in range(1000):
        loop.tick()
    jac = rig.follower.nominal_dynamics.jacobian(HOME)[:3]
    rig.set_hand_target(HOME + np.linalg.pinv(jac) @ np.array([0, 0, -0.06]), 0.0)
    contact_tick = feedback_tick = None
    for _ in range(3000):
        s = loop.tick()
        if contact_tick is None and np.abs(s.tau_ext_true).max() > 1.0:
            contact_tick = s.tick
        if contact_tick is not None and np.abs(s.tau_leader).max() > 0:
            feedback_tick = s.tick
            break
    if contact_tick is None or feedback_tick is None:
        print("contact latency: no contact reached")
    else:
        print(
            f"contact-to-leader-torque latency at {ticks_rate_hz:.0f} Hz: "
            f"{feedback_tick - contact_tick} tick(s)  [<= 2]"
        )
    rig.close()


def real_time_factor(rig, seconds: float = 5.0) -> None:
    loop = _loop(rig, 50.0)
    n = int(seconds * 50)
    t0 = time.perf_counter()
    for _ in range(n):
        loop.tick()
    wall = time.perf_counter() - t0
    print(f"simulation real-time factor at 50 Hz (20 physics steps/tick): {seconds / wall:.1f}x")


def compensation_cost(ticks: int) -> None:
    """Tick time and the compensation stage, compensation off vs on, interleaved."""
    from gelloforce.sim.leader_dynamics import LeaderDynamicsConfig
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(SimRigConfig(task=None, leader_dynamics=LeaderDynamicsConfig()))
    loops = {
        on: TeleopLoop.for_rig(rig, LoopConfig(rate_hz=1000.0, compensation=on))
        for on in (False, True)
    }
    for loop in loops.values():
        for _ in range(50):
            loop.tick()
    times: dict[bool, list[float]] = {False: [], True: []}
    stage: list[float] = []
    for k in range(ticks):
        rig.set_hand_target(HOME + 0.2 * np.sin(2 * np.pi * k / 2000), 0.0)
        for on, loop in loops.items():
            t0 = time.perf_counter()
            sample = loop.tick()
            times[on].append(time.perf_counter() - t0)
            if on:
                stage.append(sample.stage_s["compensation"])
    off50, off99 = percentiles_ms(times[False])
    on50, on99 = percentiles_ms(times[True])
    c50, c99 = percentiles_ms(stage)
    print(
        f"leader compensation, rigid-body virtual GELLO, {ticks} ticks each, interleaved:\n"
        f"    tick without  p50 {off50 * 1e3:7.1f} us  p99 {off99 * 1e3:7.1f} us\n"
        f"    tick with     p50 {on50 * 1e3:7.1f} us  p99 {on99 * 1e3:7.1f} us\n"
        f"    compensation  p50 {c50 * 1e3:7.1f} us  p99 {c99 * 1e3:7.1f} us "
        f"(gravity, friction, limits)"
    )
    rig.close()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument(
        "--realtime-hz",
        type=float,
        nargs="+",
        default=[500.0, 1000.0, 2000.0],
        help="real-time rates to try, ascending; the sweep stops at the first that fails",
    )
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument(
        "--franka-sim",
        action="store_true",
        help="also the franka-sim row: the 50 Hz loop with the FR3 adapter, in-process "
        "(baseline) against robot process, --runs times each",
    )
    parser.add_argument(
        "--runs", type=int, default=3, help="runs per real-time and franka-sim design"
    )
    parser.add_argument(
        "--only-franka-sim", action="store_true", help="the franka-sim row and nothing else"
    )
    parser.add_argument(
        "--compensation-only",
        action="store_true",
        help="only measure leader compensation's cost per tick (with and without)",
    )
    args = parser.parse_args()
    if args.compensation_only:
        compensation_cost(args.ticks)
        return
    if args.only_franka_sim:
        from fr3_rows import franka_sim_rows

        franka_sim_rows(args.seconds, args.runs)
        return

    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(SimRigConfig(task=None))
    stepped(rig, args.ticks, args.runs)
    # The baseline in the same run: the SDK's own busy-polling read, physics before reply.
    realtime_compare(rig, args.realtime_hz[0], args.seconds, args.runs)
    realtime_sweep(rig, args.realtime_hz, args.seconds, args.runs)
    rig.reset(0)
    contact_latency()
    rig.reset(0)
    real_time_factor(rig)
    compensation_cost(min(args.ticks, 2000))
    if args.franka_sim:
        # Last: its in-process baseline leaves this process slower (measured: the stepped
        # tick's p99 0.68-0.72 ms in a fresh process, 1.0 ms after these rows).
        from fr3_rows import franka_sim_rows

        franka_sim_rows(args.seconds, args.runs)


if __name__ == "__main__":
    main()
