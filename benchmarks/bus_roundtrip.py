"""Bus round trip: one SYNC_READ (8 servos, block 126..135) + one SYNC_WRITE (8 goal currents).

Prints p50/p99 of the pair over a pty (the virtual GELLO in its own process, opened by the
official SDK exactly like a USB adapter) and over the in-process port, and the highest
loop rate each sustains (1 / mean). Targets (issue #2): p50 <= 1 ms over the pty,
<= 0.2 ms in-process.

    python benchmarks/bus_roundtrip.py [--iterations 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _common import percentiles_ms, virtual_gello_process
from gelloforce.control.dynamixel.bus import DynamixelBus
from gelloforce.control.dynamixel.control_table import Reg

IDS = tuple(range(1, 9))


def measure(bus: DynamixelBus, iterations: int) -> list[float]:
    for servo_id in IDS:
        bus.ping(servo_id)
    zeros = dict.fromkeys(IDS, 0)
    for _ in range(50):  # warm-up
        bus.read_state(IDS)
        bus.sync_write(Reg.GOAL_CURRENT, zeros)
    times = []
    for _ in range(iterations):
        t0 = time.perf_counter()
        bus.read_state(IDS)
        bus.sync_write(Reg.GOAL_CURRENT, zeros)
        times.append(time.perf_counter() - t0)
    return times


def report(name: str, times: list[float], target_ms: float) -> None:
    p50, p99 = percentiles_ms(times)
    rate = 1.0 / float(np.mean(times))
    verdict = "meets" if p50 <= target_ms else "MISSES"
    print(
        f"{name:<11} p50 {p50:6.3f} ms  p99 {p99:6.3f} ms  max loop rate {rate:7.0f} Hz  ({verdict} p50 <= {target_ms} ms)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--iterations", type=int, default=2000)
    args = parser.parse_args()

    from gelloforce.sim.transports import InProcessPort
    from gelloforce.sim.virtual_gello import VirtualGello, VirtualGelloConfig

    gello = VirtualGello(VirtualGelloConfig(baud_rate_bps=4_000_000))
    port = InProcessPort(gello)
    port.openPort()
    port.setBaudRate(4_000_000)
    inproc = measure(DynamixelBus(port), args.iterations)

    with virtual_gello_process() as path, DynamixelBus.open(path, baud_rate=4_000_000) as bus:
        pty = measure(bus, args.iterations)

    print(
        f"sync read (8 servos, addr 126, 10 bytes) + sync write (8 x Goal Current), {args.iterations} iterations"
    )
    report("pty", pty, 1.0)
    report("in-process", inproc, 0.2)
    print(f"pty / in-process p50 ratio: {np.median(pty) / np.median(inproc):.1f}x")


if __name__ == "__main__":
    main()
