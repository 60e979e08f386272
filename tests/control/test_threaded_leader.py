"""The GELLO's bus on a thread of its own, over a real pty to the virtual GELLO."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import numpy as np
import pytest

from gelloforce.control.calibration import GelloCalibration, solve_offsets
from gelloforce.control.clock import RealTimeClock
from gelloforce.control.dynamixel.bus import DynamixelBus
from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.control.dynamixel.errors import DynamixelError
from gelloforce.control.leader import GelloLeader
from gelloforce.control.threaded_leader import ThreadedLeader
from gelloforce.sim.transports import PtyTransport
from gelloforce.sim.virtual_gello import VirtualGello, VirtualGelloConfig

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def rig() -> Iterator[tuple[ThreadedLeader, VirtualGello]]:
    gello = VirtualGello(VirtualGelloConfig(baud_rate_bps=4_000_000))
    with PtyTransport(gello) as transport:
        bus = DynamixelBus.open(transport.device_path, baud_rate=4_000_000, retries=0)
        # The stall limit generous (its own test sets 50 ms): a loaded machine may keep
        # the bus thread off a core longer than a real rig's 0.1 s.
        leader = ThreadedLeader(
            GelloLeader(bus, GelloCalibration()), wait_s=0.05, stale_after_s=5.0
        )
        leader.connect()
        yield leader, gello
        leader.disconnect()
        bus.close()


def _goal_current_raw(gello: VirtualGello, servo_id: int) -> int:
    return gello.servo(servo_id).get(Reg.GOAL_CURRENT)


def test_commands_reach_the_servos_and_the_next_read_comes_after_them(rig) -> None:
    leader, gello = rig
    first = leader.read()
    tau = np.array([0.05, -0.05, 0.05, -0.05, 0.05, -0.05, 0.05])
    sent = leader.command_torque(tau)
    # What command_torque returns is what the synchronous leader would have sent.
    np.testing.assert_allclose(
        sent, leader.leader.goal_current_ma(leader.leader.goal_current_raw(tau))
    )
    state = leader.read()  # waits (<= wait_s) for the write + read the command started
    assert state.time_s > first.time_s
    assert leader.stale_reads == 0
    units = [gello.servo(i).spec.current_unit_ma for i in range(1, 9)]
    written = np.array([_goal_current_raw(gello, i) * units[i - 1] for i in range(1, 9)])
    np.testing.assert_allclose(written, sent)
    leader.zero_torque()
    leader.read()
    assert all(_goal_current_raw(gello, i) == 0 for i in range(1, 9))


def test_a_silent_servo_is_raised_by_the_next_read_and_the_bus_recovers(rig) -> None:
    leader, gello = rig
    # The failed cycle takes the bus's reply timeout: wait for it (a loaded machine took
    # longer than 50 ms, and the read then rightly returned the previous state).
    leader.wait_s = 5.0
    gello.silence(4)
    leader.zero_torque()
    with pytest.raises(DynamixelError):
        leader.read()
    gello.unsilence(4)
    leader.zero_torque()
    assert np.isfinite(leader.read().q_rad).all()


def test_a_slow_bus_gives_the_previous_state_and_counts_it(rig) -> None:
    leader, gello = rig
    leader.wait_s = 0.0
    before = leader.read()
    release = threading.Event()
    gate = leader.leader.read

    def slow_read():
        release.wait(5.0)  # the serial round trip, stretched past the loop's wait
        return gate()

    leader.leader.read = slow_read  # type: ignore[method-assign]
    leader.zero_torque()
    assert leader.read() is before  # the loop does not wait for the bus
    assert leader.stale_reads == 1
    release.set()
    leader.wait_s = 1.0
    assert leader.read().time_s > before.time_s


def test_a_bus_thread_that_completes_no_cycle_for_too_long_is_a_bus_failure(rig) -> None:
    """Stale reads are for a bus a little slow, not for one that stopped: past
    ``stale_after_s`` without a cycle, ``read`` raises, so the loop's watchdog trips
    (as the bus process's leader does); once the bus answers again, reads recover."""
    import time

    leader, gello = rig
    leader.wait_s = 0.0
    leader.stale_after_s = 0.05
    release = threading.Event()
    gate = leader.leader.read

    def stuck_read():
        release.wait(10.0)
        return gate()

    leader.leader.read = stuck_read  # type: ignore[method-assign]
    leader.zero_torque()
    deadline = time.monotonic() + 5.0
    raised = None
    while raised is None and time.monotonic() < deadline:
        try:
            leader.read()  # stale, then, past 50 ms, a failure
        except DynamixelError as exc:
            raised = exc
        time.sleep(0.005)
    assert raised is not None and "completed no cycle for" in str(raised)
    assert "limit 50 ms" in str(raised)
    release.set()
    leader.leader.read = gate  # type: ignore[method-assign]
    leader.wait_s = 1.0
    leader.zero_torque()
    assert np.isfinite(leader.read().q_rad).all()


def test_a_bus_thread_that_dies_says_why_on_every_read(rig) -> None:
    """Not a servo's error: the USB adapter pulled out under the bus thread (an OSError
    from the port). The thread cannot go on; every read says so, none returns the last
    state as if the operator held still."""
    leader, gello = rig
    leader.wait_s = 1.0

    def unplugged():
        raise OSError(5, "Input/output error")

    leader.leader.read = unplugged  # type: ignore[method-assign]
    leader.zero_torque()
    for _ in range(2):
        with pytest.raises(DynamixelError, match="bus thread stopped: OSError"):
            leader.read()


def test_the_fp_loop_at_500_hz_tracks_with_the_bus_on_its_thread() -> None:
    """The FP loop at 500 Hz real time, leader over the pty on its thread, engaged, moving."""
    from gelloforce.control.loop import LoopConfig, TeleopLoop
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(SimRigConfig(task=None))
    gello = VirtualGello(VirtualGelloConfig(baud_rate_bps=4_000_000))
    try:
        with PtyTransport(gello) as transport:
            bus = DynamixelBus.open(transport.device_path, baud_rate=4_000_000)
            gello_leader = GelloLeader(bus, GelloCalibration())
            gello_leader.connect()
            theta = gello_leader.read_servo_angles()[0][:7]
            # The virtual GELLO starts in Franka's home pose with zero offsets: calibrate.
            gello_leader.calibration = GelloCalibration(
                joint_offsets_rad=solve_offsets(theta, (1,) * 7, theta).offsets_rad
            )
            # What is tested here is tracking at 500 Hz, not the stall limit (its own test
            # above): a loaded two-core machine may keep the bus thread off a core for
            # longer than the 0.1 s a real rig allows (a CI run beside two trainings did).
            leader = ThreadedLeader(gello_leader, stale_after_s=5.0)
            leader.connect()
            clock = RealTimeClock(500.0)
            loop = TeleopLoop(
                leader,
                rig.follower,
                LoopConfig(rate_hz=500.0, controller="fp", k_f=0.015),
                clock=clock,
                simulated=[rig.follower],
            )
            loop.run(lambda: False, max_ticks=loop.config.bias_calibration_ticks)
            assert loop.bias_calibrated
            loop.engage()
            target = gello.true_joint_positions()
            target[0] += 0.2
            gello.hand.set_target(target)
            loop.run(lambda: False, max_ticks=loop.tick_count + 1000)
            leader.disconnect()
            bus.close()
        assert loop.engaged and loop.safety.fault is None and loop.bus_errors == 0, (
            loop.safety.fault,
            loop.bus_errors,
            leader.stale_reads,
        )
        q_follower = rig.follower.state().q_rad
        assert abs(q_follower[0] - target[0]) < 0.05  # the follower followed the hand
    finally:
        rig.close()


def test_compensation_reads_the_wrapped_gello_s_calibration(rig) -> None:
    """Issue 17: the loop builds compensation from ``leader.calibration``; through the
    threaded bus that must still be the GELLO's, identified masses included."""
    import dataclasses

    from gelloforce.control.feedback.compensation import build_compensation
    from gelloforce.control.leader_model import LeaderModel

    leader, _ = rig
    identified = 1.2 * LeaderModel().gravity_parameters
    leader.leader.calibration = dataclasses.replace(
        leader.leader.calibration, gravity_parameters=tuple(identified.tolist())
    )
    assert leader.calibration is leader.leader.calibration
    compensation = build_compensation(calibration=leader.calibration)
    np.testing.assert_allclose(compensation.model.gravity_parameters, identified)
