"""Clocks for the control loop: the same loop code runs on wall time or stepped time.

``RealTimeClock`` sleeps to the next tick boundary on the monotonic clock and counts the
ticks it missed (overruns) instead of trying to catch up, so a hiccup never turns into a
burst of late commands. ``SteppedClock`` advances exactly one period per tick without
sleeping: a simulation then runs deterministically and as fast as the CPU allows.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field


@dataclass
class _FixedRateClock:
    """What both clocks share: a rate, its period, and the tick/overrun counters."""

    rate_hz: float
    overruns: int = field(default=0, init=False)
    ticks: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if self.rate_hz <= 0:
            raise ValueError("rate_hz must be > 0")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def stop(self) -> None:
        """The end of a run (the real-time clock restores its thread's scheduling)."""


@dataclass
class RealTimeClock(_FixedRateClock):
    """Fixed-rate wall-clock ticks with overrun counting."""

    #: Sleep until this close to the deadline, then spin: sleep() overshoots ~0.1 ms.
    spin_s: float = 0.0002
    #: SCHED_FIFO priority (1-99) for the loop thread, as libfranka recommends for its own
    #: loop; None leaves the scheduler alone. Refused without CAP_SYS_NICE: then a warning.
    realtime_priority: int | None = None
    _next_s: float | None = field(default=None, init=False)
    _start_s: float = field(default=0.0, init=False)
    #: How the loop's thread is scheduled since ``start`` (for the status and the logs).
    scheduling: str = field(default="normal", init=False)
    _saved_scheduling: tuple[int, os.sched_param] | None = field(default=None, init=False)

    def stop(self) -> None:
        """Give the calling thread back the scheduling it had before ``start`` (a thread
        that runs something else after the loop must not keep the loop's priority)."""
        saved, self._saved_scheduling = self._saved_scheduling, None
        if saved is not None:
            try:
                os.sched_setscheduler(0, saved[0], saved[1])
            except OSError:
                return
            self.scheduling = "normal"

    def now(self) -> float:
        return time.monotonic() - self._start_s

    def tick_time(self, tick: int) -> float:
        """Timestamp of tick number ``tick``: the wall clock, as measured."""
        return self.now()

    def start(self) -> None:
        if self.realtime_priority is not None:
            if self._saved_scheduling is None:
                self._saved_scheduling = (os.sched_getscheduler(0), os.sched_getparam(0))
            granted = request_realtime_priority(self.realtime_priority)
            self.scheduling = (
                f"SCHED_FIFO {self.realtime_priority}"
                if granted
                else f"normal (SCHED_FIFO {self.realtime_priority} refused)"
            )
        self._start_s = time.monotonic()
        self._next_s = self._start_s + self.period_s
        self.ticks = 0
        self.overruns = 0

    def wait(self) -> None:
        """Block until the next tick; count an overrun if we are already past it."""
        if self._next_s is None:
            self.start()
        assert self._next_s is not None
        now = time.monotonic()
        if now > self._next_s:
            missed = int((now - self._next_s) / self.period_s) + 1
            self.overruns += 1
            self._next_s += missed * self.period_s
        else:
            remaining = self._next_s - now
            if remaining > self.spin_s:
                time.sleep(remaining - self.spin_s)
            while time.monotonic() < self._next_s:
                pass
            self._next_s += self.period_s
        self.ticks += 1


@dataclass
class SteppedClock(_FixedRateClock):
    """Simulated time: each ``wait()`` advances one period instantly."""

    def now(self) -> float:
        return self.ticks * self.period_s

    def tick_time(self, tick: int) -> float:
        """Timestamp of tick number ``tick``: exactly ``tick`` periods, by construction."""
        return tick * self.period_s

    def start(self) -> None:
        self.ticks = 0

    def wait(self) -> None:
        self.ticks += 1


def request_realtime_priority(priority: int) -> bool:
    """Run the calling thread under SCHED_FIFO; returns False (and warns) if refused.

    With ``SCHED_RESET_ON_FORK``: threads and processes the caller starts later (a
    gripper worker, the virtual GELLO, franka-sim, a bus process that asks for its own
    priority) begin in the normal class instead of inheriting the loop's priority.
    """
    if not 1 <= priority <= 99:
        raise ValueError("realtime priority must be in 1..99")
    try:
        policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except (PermissionError, AttributeError, OSError) as exc:
        warnings.warn(
            f"could not get SCHED_FIFO priority {priority} ({exc}); running at normal "
            "priority, expect more overruns (grant CAP_SYS_NICE or run as root)",
            stacklevel=2,
        )
        return False
    return True


CLOCKS = {"realtime": RealTimeClock, "stepped": SteppedClock}
