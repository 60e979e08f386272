"""The host's real-time set-up: SCHED_FIFO priorities, and CPUs kept out of deep idle.

What a libfranka host is asked to provide (a real-time scheduling class for the robot's
loop), applied to the whole chain a tick waits for, best effort, while a real-time
clock runs (``gelloforce control --realtime-setup``):

* **SCHED_FIFO** for the loop's thread (``LOOP_PRIORITY``), the GELLO's bus process
  below it (``BUS_PROCESS_PRIORITY``: it never preempts a tick on the loop's core, and
  preempts everything else when its reply arrives), the FR3's robot process above both
  (80, ``control/follower/fr3_realtime.py``: a 1 kHz loop that mostly waits). A task in
  the normal class that wakes up waits for the running one's time slice (EEVDF: up to a
  few ms on a busy core); a FIFO task runs at once.
* **The CPU wake-up latency request** (:class:`CpuLatencyRequest`, below).

Measured (``benchmarks/loop_rate.py``, 2-core VM, each with the baseline in the same
run): see docs/control.md and docs/benchmarks.md.

Keep the CPUs out of deep idle states while a real-time loop runs (Linux PM QoS).

Why: a loop that sleeps between ticks, and the GELLO and robot processes it waits for,
wake up on a CPU that went idle in between. How long that wake-up takes is the idle
state's exit latency: microseconds from a shallow C-state, up to hundreds from a deep one,
and on a virtual machine whose idle vCPUs halt, the hypervisor's time to resume the vCPU.
Measured on the 2-core development VM (``benchmarks/loop_rate.py``): a GELLO sync read
paced at 50 Hz, 1.1-1.3 ms p50 with the vCPUs allowed to halt, 0.7-0.9 ms with this
request held; with franka-sim on the same machine its p99 went from 2.0-2.1 ms to
1.3-1.5 ms (the virtual GELLO's responder at SCHED_FIFO as well).

The kernel's interface for it is ``/dev/cpu_dma_latency``: a process writes the largest
wake-up latency it tolerates (a 32-bit integer, microseconds) and the request holds as
long as the file stays open; cpuidle then only picks idle states that wake up faster
(0: polling idle). It is what ``cyclictest`` does while it measures, and the standard
step of a real-time Linux set-up. Its price is power and heat: idle CPUs spin. So it is
held only while a real-time clock runs, and released when the loop stops.

Opening the file needs root (or a udev rule giving the control user write access, see
docs/control.md); refused, the loop runs without it and says so.
"""

from __future__ import annotations

import os
import struct
from types import TracebackType

DEVICE = "/dev/cpu_dma_latency"

#: SCHED_FIFO priorities of the real-time set-up (see the module docstring).
LOOP_PRIORITY = 60
BUS_PROCESS_PRIORITY = 55
#: The virtual GELLO's responder in benchmarks and tests: it stands for servo firmware,
#: which answers whatever the host runs.
VIRTUAL_GELLO_PRIORITY = 50


#: Whether the real-time set-up holds the wake-up latency request. Measured on the 2-core
#: VM, each pair interleaved in one run: at 50 Hz against franka-sim the GELLO read's p99
#: fell with it (median 2.25 -> 1.72 ms, 3 runs each); at 500 Hz it made no clear
#: difference (ticks late, median 0.10 % without, 0.08 % with, 4 runs each). A slow
#: loop sleeps long enough for the CPUs to halt, and waking them is what the request
#: saves. (A first comparison had it lengthen the 500 Hz tail; in that run the loop's
#: SCHED_FIFO leaked into every process the benchmark started afterwards, which
#: ``request_realtime_priority`` now prevents.) Its price is that idle CPUs spin:
#: ``--cpu-latency free`` leaves them to idle, ``auto`` (the default) and ``hold`` hold it.
def holds_cpu_latency(rate_hz: float, choice: str = "auto") -> bool:
    """Whether the real-time set-up holds the CPU wake-up latency request (``choice``:
    auto, hold or free; ``rate_hz`` is kept for a rate-dependent rule, none is needed)."""
    if choice not in CPU_LATENCY_CHOICES:
        raise ValueError(f"cpu latency choice must be one of {CPU_LATENCY_CHOICES}, got {choice!r}")
    return choice != "free"


CPU_LATENCY_CHOICES = ("auto", "hold", "free")


class CpuLatencyRequest:
    """A held PM QoS request: CPUs wake within ``max_latency_us`` while it is open."""

    def __init__(self, max_latency_us: int = 0, device: str = DEVICE) -> None:
        if max_latency_us < 0:
            raise ValueError("max_latency_us must be >= 0")
        self.max_latency_us = max_latency_us
        self.device = device
        self._fd: int | None = None
        #: Why the request is not held (None while it is, or before ``open``).
        self.refused: str | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def describe(self) -> str:
        """One line for logs and status: what was asked and whether the kernel took it."""
        if self.held:
            return f"CPU wake-up latency held at <= {self.max_latency_us} us ({self.device})"
        return f"CPU wake-up latency not held ({self.refused or 'not requested'})"

    def open(self) -> bool:
        """Make the request; returns whether it is held (never raises for a refusal)."""
        if self._fd is not None:
            return True
        try:
            fd = os.open(self.device, os.O_WRONLY)
        except OSError as exc:
            self.refused = f"{self.device}: {exc.strerror or exc}"
            return False
        try:
            os.write(fd, struct.pack("=i", self.max_latency_us))
        except OSError as exc:
            os.close(fd)
            self.refused = f"{self.device}: {exc.strerror or exc}"
            return False
        self._fd, self.refused = fd, None
        return True

    def close(self) -> None:
        """Withdraw the request (closing the file is what withdraws it)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> CpuLatencyRequest:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def fifo_allowed(priority: int = LOOP_PRIORITY) -> bool:
    """Whether this process may use SCHED_FIFO at ``priority`` (root, CAP_SYS_NICE or an
    rtprio limit at least that high): tried on the calling thread and put back."""
    try:
        original = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):
        return False
    os.sched_setscheduler(0, original[0], original[1])
    return True


def cpu_latency_writable(device: str = DEVICE) -> bool:
    """Whether the CPU wake-up latency request can be made here."""
    return os.access(device, os.W_OK)


def host_advice() -> list[str]:
    """What to change on this host for the real-time set-up (``gelloforce doctor``)."""
    advice = []
    if not fifo_allowed():
        advice.append(
            "allow real-time scheduling for the control user (as libfranka needs anyway): "
            "'@realtime - rtprio 99' in /etc/security/limits.conf and the user in group "
            "realtime, or CAP_SYS_NICE; without it the loop runs at normal priority"
        )
    if not cpu_latency_writable():
        advice.append(
            f'let the control user write {DEVICE} (udev rule: KERNEL=="cpu_dma_latency", '
            'GROUP="realtime", MODE="0660"); without it slow loops pay the CPUs\' wake-up'
        )
    return advice
