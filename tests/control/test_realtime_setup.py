"""The host's real-time set-up: the CPU wake-up latency request and the loop's scheduling."""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import pytest

from gelloforce.control.clock import RealTimeClock
from gelloforce.control.realtime_setup import (
    DEVICE,
    LOOP_PRIORITY,
    CpuLatencyRequest,
    fifo_allowed,
    holds_cpu_latency,
)

CPUIDLE = Path("/sys/devices/system/cpu/cpu0/cpuidle")


def test_the_request_writes_the_latency_and_holds_it_until_closed(tmp_path) -> None:
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    with CpuLatencyRequest(25, device=str(device)) as request:
        assert request.held
        assert int.from_bytes(device.read_bytes(), "little", signed=True) == 25
        assert "held at <= 25 us" in request.describe()
    assert not request.held


def test_a_refused_request_says_why_and_does_not_raise(tmp_path) -> None:
    request = CpuLatencyRequest(0, device=str(tmp_path / "no-such-device"))
    assert request.open() is False
    assert not request.held
    assert "no-such-device" in request.describe() and "not held" in request.describe()
    request.close()  # nothing to close: fine
    with pytest.raises(ValueError):
        CpuLatencyRequest(-1)


def _deep_state_usage() -> int:
    """Entries into every idle state but polling, over all CPUs."""
    total = 0
    for cpu in Path("/sys/devices/system/cpu").glob("cpu[0-9]*"):
        for state in (cpu / "cpuidle").glob("state*"):
            if (state / "name").read_text().strip() != "POLL":
                total += int((state / "usage").read_text())
    return total


@pytest.mark.skipif(
    not os.access(DEVICE, os.W_OK)
    or not (CPUIDLE / "state0" / "name").exists()
    or (CPUIDLE / "state0" / "name").read_text().strip() != "POLL",
    reason="needs a writable /dev/cpu_dma_latency and cpuidle with a polling state",
)
def test_while_held_the_cpus_idle_by_polling_only() -> None:
    with CpuLatencyRequest(0) as request:
        assert request.held
        time.sleep(0.05)  # idle periods that began before the request
        before = _deep_state_usage()
        time.sleep(0.3)
        during = _deep_state_usage() - before
    assert during == 0, f"{during} entries into deep idle states while the request was held"


def test_the_loop_clock_reports_its_scheduling() -> None:
    clock = RealTimeClock(100.0, realtime_priority=LOOP_PRIORITY)
    original = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        with contextlib.nullcontext() if fifo_allowed() else pytest.warns(UserWarning):
            clock.start()
        if fifo_allowed():
            assert clock.scheduling == f"SCHED_FIFO {LOOP_PRIORITY}"
            policy = os.sched_getscheduler(0)
            # What the loop starts later (threads, processes) does not inherit it.
            assert policy == os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
        else:
            assert "refused" in clock.scheduling
        clock.stop()  # the end of the run hands the thread its old scheduling back
        assert os.sched_getscheduler(0) == original[0]
    finally:
        os.sched_setscheduler(0, original[0], original[1])


def test_the_latency_request_is_held_unless_the_cpus_are_left_free() -> None:
    assert holds_cpu_latency(50.0) and holds_cpu_latency(500.0)
    assert holds_cpu_latency(500.0, "hold") and not holds_cpu_latency(50.0, "free")
    with pytest.raises(ValueError, match="auto"):
        holds_cpu_latency(50.0, "sometimes")


def test_the_cli_turns_the_set_up_on_for_a_real_rig_or_a_fast_loop() -> None:
    from gelloforce.app.cli import CommandError
    from gelloforce.app.commands.options import leader_bus_for, use_realtime_setup

    assert use_realtime_setup("auto", 50.0, real_rig=True)
    assert not use_realtime_setup("auto", 50.0, real_rig=False)
    assert use_realtime_setup("auto", 500.0, real_rig=False)
    assert not use_realtime_setup("off", 500.0, real_rig=True)
    assert leader_bus_for("auto", 50.0) == "tick" and leader_bus_for("auto", 500.0) == "process"
    assert leader_bus_for("thread", 500.0) == "thread"
    with pytest.raises(CommandError, match="--leader-bus"):
        leader_bus_for("on", 50.0)
