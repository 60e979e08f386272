"""The franka-sim row of ``benchmarks/loop_rate.py``: the 50 Hz loop with the FR3 adapter.

franka-sim (its own venv, ``.venv-franka-sim``; the tests' launcher) plays the FR3 on
127.0.0.1; the virtual GELLO runs in its own process on a pty. The designs, in the same
run (``FR3_DESIGNS``):

* **in-process** (the baseline, the design before issue 13): the 1 kHz libfranka loop
  (``control/follower/fr3_realtime.py``) runs in a thread of the control process, where
  pylibfranka's blocking ``readOnce`` holds the GIL while it waits for the robot;
* **robot process**: the same loop in a process of its own, exchanging targets and
  state through shared memory; the GELLO read in the tick;
* **robot process, bus thread**: with the GELLO's bus on a thread of its own
  (``control/threaded_leader.py``);
* **robot process, real-time set-up**: the read in the tick, with SCHED_FIFO for the
  loop and the virtual GELLO's responder and the CPU wake-up latency held
  (``control/realtime_setup.py``): what ``gelloforce control`` runs at 50 Hz on a real rig;
* **robot process, bus process, real-time**: the bus in a process of its own
  (``control/leader_process.py``), what it runs above 100 Hz.

Reported per design: ticks late (overruns) and the leader's sync read (p50/p99; with the
bus thread or process, timed where the read runs).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from _common import ROOT, percentiles_ms, use_checkout_tests, virtual_gello_process
from gelloforce.control.realtime_setup import (
    BUS_PROCESS_PRIORITY,
    LOOP_PRIORITY,
    VIRTUAL_GELLO_PRIORITY,
)

#: The FR3 model's start pose in franka-sim (tests/control/follower/test_fr3_franka_sim.py).
SIM_Q0 = [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785]


class _ThreadProcess:
    """What PylibfrankaFollower needs of its robot process, for a thread."""

    def __init__(self, thread: threading.Thread) -> None:
        self.thread = thread
        self.pid = os.getpid()
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.thread.is_alive():
            return None
        self.returncode = 0
        return 0

    def wait(self, timeout: float | None = None) -> int:
        self.thread.join(timeout)
        return self.poll() or 0

    def kill(self) -> None:  # the loop stops on STOP; a thread cannot be killed
        pass

    terminate = kill


def _in_process_follower(config: Any, stale_after_s: float) -> Any:
    """The FR3 adapter with its 1 kHz loop in a thread of this process (the baseline)."""
    from gelloforce.control.follower import fr3_realtime as rt
    from gelloforce.control.follower.pylibfranka_follower import PylibfrankaFollower

    class InProcessFR3(PylibfrankaFollower):
        def _start_robot_process(self, recover: bool) -> None:
            import subprocess

            real_popen = subprocess.Popen

            def popen(argv: list[str], **_: Any) -> _ThreadProcess:
                settings = rt.RealtimeSettings.from_json(argv[-1])
                thread = threading.Thread(target=rt.run, args=(settings,), daemon=True)
                thread.start()
                return _ThreadProcess(thread)

            subprocess.Popen = popen  # type: ignore[misc,assignment]
            try:
                super()._start_robot_process(recover)
            finally:
                subprocess.Popen = real_popen  # type: ignore[misc]

    return InProcessFR3(config, stale_after_s=stale_after_s)


@dataclass(frozen=True)
class FR3Design:
    """One way to run the 50 Hz loop against franka-sim."""

    name: str
    robot_loop: str = "process"  # "thread": the baseline, libfranka's loop in this process
    leader_bus: str = "tick"  # tick, thread (control/threaded_leader.py), process
    #: SCHED_FIFO for the loop (60), the bus process (55) and the virtual GELLO's
    #: responder (50, a servo answers whatever the host runs), and the CPU wake-up
    #: latency request held (control/realtime_setup.py).
    realtime: bool = False


FR3_DESIGNS = (
    FR3Design("in-process (baseline)", robot_loop="thread"),
    FR3Design("robot process"),
    FR3Design("robot process, bus thread", leader_bus="thread"),
    FR3Design("robot process, real-time set-up", realtime=True),
    FR3Design("robot process, bus process, real-time", leader_bus="process", realtime=True),
)


def fr3_loop_run(
    design: FR3Design, seconds: float, fsim_python: Path, log_dir: Path
) -> dict[str, Any]:
    """One run of the 50 Hz loop against franka-sim; returns its figures."""
    sys.path.insert(0, str(ROOT))  # the tests' franka-sim launcher (before site-packages)
    from gelloforce.control.calibration import GelloCalibration
    from gelloforce.control.clock import RealTimeClock
    from gelloforce.control.dynamixel.bus import DynamixelBus
    from gelloforce.control.follower.franka_common import FrankaConfig
    from gelloforce.control.follower.pylibfranka_follower import PylibfrankaFollower
    from gelloforce.control.leader import GelloLeader
    from gelloforce.control.leader_process import ProcessLeader
    from gelloforce.control.loop import LoopConfig, TeleopLoop
    from gelloforce.control.realtime_setup import CpuLatencyRequest, holds_cpu_latency
    from gelloforce.control.threaded_leader import ThreadedLeader
    from tests.control.follower.franka_sim_server import running_franka_sim

    rate_hz = 50.0
    config = FrankaConfig(hostname="127.0.0.1", use_gripper=False)
    stale_s = 0.5  # franka-sim is a Python 1 kHz server: it stalls where a robot would not
    gello_args = ("--priority", str(VIRTUAL_GELLO_PRIORITY)) if design.realtime else ()
    latency = CpuLatencyRequest(0)
    with (
        running_franka_sim(fsim_python, log_dir),
        virtual_gello_process(4_000_000, [*SIM_Q0, 0.0], *gello_args) as path,
        contextlib.ExitStack() as stack,
    ):
        if design.realtime and holds_cpu_latency(rate_hz):
            stack.enter_context(latency)
        follower = (
            _in_process_follower(config, stale_s)
            if design.robot_loop == "thread"
            else PylibfrankaFollower(config, stale_after_s=stale_s)
        )
        follower.connect()
        stack.callback(follower.disconnect)
        bus_reads: list[float] = []
        leader: Any
        if design.leader_bus == "process":
            leader = ProcessLeader(
                path,
                GelloCalibration(),
                realtime_priority=BUS_PROCESS_PRIORITY if design.realtime else None,
            )
        else:
            bus = stack.enter_context(DynamixelBus.open(path, 4_000_000))
            gello = GelloLeader(bus, GelloCalibration())
            gello.connect()
            leader = gello
            if design.leader_bus == "thread":
                # The sync read itself, timed on the bus thread (the loop's read stage
                # then only measures how long the loop waited for it).
                sync_read = gello.read

                def timed_read() -> Any:
                    t0 = time.perf_counter()
                    state = sync_read()
                    bus_reads.append(time.perf_counter() - t0)
                    return state

                gello.read = timed_read  # type: ignore[method-assign]
                leader = ThreadedLeader(gello)
        leader.connect()
        stack.callback(leader.disconnect)
        clock = RealTimeClock(rate_hz, realtime_priority=LOOP_PRIORITY if design.realtime else None)
        loop = TeleopLoop(leader, follower, LoopConfig(rate_hz=rate_hz), clock=clock)
        for _ in range(int(rate_hz)):  # one second disengaged: bias calibration
            loop.tick()
        loop.engage()
        n = int(seconds * rate_hz)
        reads, writes = [], []
        loop.listeners.append(lambda s: reads.append(s.stage_s["leader_read"]))
        loop.listeners.append(lambda s: writes.append(s.stage_s["leader_write"]))
        if isinstance(leader, ProcessLeader):
            # The bus process times its own read; one figure per completed cycle.
            seen = [leader.cycles]

            def bus_read(_: Any) -> None:
                if leader.cycles != seen[0]:
                    seen[0] = leader.cycles
                    bus_reads.append(leader.last_read_s)

            loop.listeners.append(bus_read)
        overruns0 = clock.overruns
        bus_reads.clear()
        t0 = time.perf_counter()
        loop.run(lambda: False, max_ticks=loop.tick_count + n)
        wall_s = time.perf_counter() - t0
        fault = loop.safety.fault
    r50, r99 = percentiles_ms(bus_reads or reads)
    w50, w99 = percentiles_ms(writes)
    return {
        "achieved_hz": n / wall_s,
        "late_pct": 100 * (clock.overruns - overruns0) / n,
        "read_p50_ms": r50,
        "read_p99_ms": r99,
        "write_p50_ms": w50,
        "write_p99_ms": w99,
        "fault": fault or "",
        "latency": latency.describe() if design.realtime else "",
    }


def franka_sim_rows(seconds: float, runs: int) -> None:
    """Both designs, ``runs`` times each, interleaved; medians with their spread."""
    use_checkout_tests()
    from tests.control.follower.franka_sim_server import franka_sim_python

    python, why = franka_sim_python()
    if python is None:
        print(f"franka-sim row skipped: {why}")
        return
    results: dict[FR3Design, list[dict[str, Any]]] = {d: [] for d in FR3_DESIGNS}
    with tempfile.TemporaryDirectory(prefix="gelloforce-fr3-bench-") as tmp:
        for k in range(runs):
            for design in results:
                log_dir = Path(tmp) / f"{design.name.replace(' ', '-').replace(',', '')}-{k}"
                log_dir.mkdir()
                row = fr3_loop_run(design, seconds, python, log_dir)
                results[design].append(row)
                print(
                    f"  franka-sim, FR3 {design.name:<40} run {k + 1}: {row['achieved_hz']:5.1f} Hz, "
                    f"late {row['late_pct']:5.2f}%, leader read p50 {row['read_p50_ms']:.2f} "
                    f"p99 {row['read_p99_ms']:.2f} ms, write p99 {row['write_p99_ms']:.2f} ms"
                    + (f"  FAULT: {row['fault']}" if row["fault"] else "")
                )
    for design, rows in results.items():
        late = np.array([r["late_pct"] for r in rows])
        p99 = np.array([r["read_p99_ms"] for r in rows])
        print(
            f"franka-sim, 50 Hz, FR3 {design.name}: late median {np.median(late):.2f}% "
            f"(range {late.min():.2f}-{late.max():.2f}), leader sync read p99 median "
            f"{np.median(p99):.2f} ms (range {p99.min():.2f}-{p99.max():.2f})"
            "  [late < 0.5%, p99 <= 2 ms]"
        )
