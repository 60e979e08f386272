"""Clocks: exact stepped time, overrun counting in real time, optional real-time priority."""

import time

import pytest

from gelloforce.control.clock import RealTimeClock, SteppedClock


def test_stepped_clock_is_exact_and_never_sleeps():
    clock = SteppedClock(50.0)
    t0 = time.perf_counter()
    for _ in range(1000):
        clock.wait()
    assert time.perf_counter() - t0 < 0.5  # 20 simulated seconds, no sleeping
    assert clock.now() == pytest.approx(20.0)
    assert clock.tick_time(7) == pytest.approx(0.14)
    assert clock.overruns == 0


def test_realtime_clock_counts_a_late_tick_and_skips_instead_of_bursting():
    clock = RealTimeClock(100.0)
    clock.start()
    clock.wait()
    time.sleep(0.035)  # a tick that took 3.5 periods
    clock.wait()
    assert clock.overruns == 1
    before = time.monotonic()
    for _ in range(3):  # deadlines are in the future again: no catch-up burst
        clock.wait()
    assert time.monotonic() - before > 0.02
    with pytest.raises(ValueError):
        RealTimeClock(0.0)


def test_realtime_priority_request_is_validated_and_never_fatal(monkeypatch):
    import os
    import warnings

    from gelloforce.control.clock import request_realtime_priority

    with pytest.raises(ValueError):
        request_realtime_priority(0)

    def refuse(*args):
        raise PermissionError("Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert request_realtime_priority(50) is False
    assert "CAP_SYS_NICE" in str(caught[0].message)
