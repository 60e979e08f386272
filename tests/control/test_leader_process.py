"""The GELLO's bus in a process of its own, over a real pty to the virtual GELLO.

The virtual GELLO runs in this process (so the tests can look at its registers); the
bus process is a real child process that opens the pty with the SDK, as it would open a
USB adapter.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator

import numpy as np
import pytest

from gelloforce.control.calibration import GelloCalibration
from gelloforce.control.dynamixel.bus import DynamixelBus
from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.control.dynamixel.errors import DynamixelError
from gelloforce.control.leader import CurrentUnits, GelloLeader
from gelloforce.control.leader_process import (
    PID,
    ProcessLeader,
    calibration_from_dict,
    calibration_to_dict,
)
from gelloforce.sim.transports import PtyTransport
from gelloforce.sim.virtual_gello import VirtualGello, VirtualGelloConfig

pytestmark = pytest.mark.timeout(90)

CALIBRATION = GelloCalibration(
    joint_signs=(1, -1, 1, -1, 1, -1, 1),
    joint_offsets_rad=(0.1, -0.2, 0.0, 0.3, 0.0, -0.1, 0.05),
    torque_constants_nm_per_a=(1.2, 1.2, 1.1, 1.1, 0.9, 0.9, 0.9),
    notes="bench",
    extra={"who": "test"},
)


@pytest.fixture
def gello_pty() -> Iterator[tuple[VirtualGello, str]]:
    gello = VirtualGello(VirtualGelloConfig(baud_rate_bps=4_000_000))
    with PtyTransport(gello) as transport:
        yield gello, transport.device_path


@pytest.fixture
def rig(gello_pty) -> Iterator[tuple[ProcessLeader, VirtualGello, str]]:
    gello, path = gello_pty
    leader = ProcessLeader(path, CALIBRATION, wait_s=0.2)
    leader.connect()
    yield leader, gello, path
    leader.disconnect()


def _goal_current_raw(gello: VirtualGello, servo_id: int) -> int:
    return gello.servo(servo_id).get(Reg.GOAL_CURRENT)


def _synchronous(path: str) -> tuple[GelloLeader, DynamixelBus]:
    bus = DynamixelBus.open(path, baud_rate=4_000_000)
    leader = GelloLeader(bus, CALIBRATION)
    leader.connect()
    return leader, bus


def test_the_calibration_crosses_to_the_bus_process_unchanged() -> None:
    assert calibration_from_dict(calibration_to_dict(CALIBRATION)) == CALIBRATION


def test_the_goal_currents_are_those_the_synchronous_leader_would_send(gello_pty) -> None:
    _, path = gello_pty
    sync, bus = _synchronous(path)
    units = sync.current_units()
    sync.disconnect()
    bus.close()
    again = CurrentUnits.from_json(units.to_json())
    np.testing.assert_array_equal(
        again.goal_current_raw(np.full(7, 0.1)), units.goal_current_raw(np.full(7, 0.1))
    )
    leader = ProcessLeader(path, CALIBRATION, wait_s=0.2)
    leader.connect()
    try:
        assert leader.units is not None
        for name in ("signs", "kt_nm_per_a", "unit_ma", "limit_ma"):
            np.testing.assert_array_equal(getattr(leader.units, name), getattr(units, name))
        tau = np.array([0.05, -0.05, 0.05, -0.05, 0.05, -0.05, 0.05])
        np.testing.assert_array_equal(
            leader.command_torque(tau), units.goal_current_ma(units.goal_current_raw(tau))
        )
        np.testing.assert_array_equal(leader.max_torque_nm(), units.max_torque_nm())
    finally:
        leader.disconnect()


def test_commands_reach_the_servos_and_the_next_read_comes_after_them(rig) -> None:
    leader, gello, _ = rig
    first = leader.read()
    # Calibrated as the synchronous leader calibrates it: the virtual GELLO's servos turn
    # with its joints (sign +1, no offset), so q = sign * q_true - offset.
    signs, offsets = np.array(CALIBRATION.joint_signs), np.array(CALIBRATION.joint_offsets_rad)
    np.testing.assert_allclose(
        first.q_rad, signs * gello.true_joint_positions() - offsets, atol=0.01
    )
    tau = np.array([0.05, -0.05, 0.05, -0.05, 0.05, -0.05, 0.05])
    sent = leader.command_torque(tau)
    state = leader.read()  # waits (<= wait_s) for the write + read the command started
    assert state.time_s > first.time_s
    assert leader.stale_reads == 0 and leader.cycles == 1
    assert leader.last_read_s > 0 and leader.last_write_s > 0
    units = [gello.servo(i).spec.current_unit_ma for i in range(1, 9)]
    written = np.array([_goal_current_raw(gello, i) * units[i - 1] for i in range(1, 9)])
    np.testing.assert_allclose(written, sent)
    assert leader.stats.as_dict()["transactions"] > 0
    leader.zero_torque()
    leader.read()
    assert all(_goal_current_raw(gello, i) == 0 for i in range(1, 9))


def test_a_silent_servo_is_raised_by_the_next_read_and_the_bus_recovers(rig) -> None:
    leader, gello, _ = rig
    gello.silence(4)
    leader.zero_torque()
    with pytest.raises(DynamixelError) as failed:
        leader.read()
    assert failed.value.servo_id == 4, failed.value
    assert leader.stats.errors >= 1 and leader.stats.as_dict()["failures"]
    gello.unsilence(4)
    leader.zero_torque()
    state = leader.read()
    assert np.all(np.isfinite(state.q_rad))


def test_a_slow_bus_gives_the_previous_state_and_counts_it(rig) -> None:
    leader, gello, _ = rig
    leader.wait_s = 0.0  # the loop does not wait at all
    before = leader.read()
    # Holding the emulator's lock keeps its responder from answering, so the bus
    # process's cycle cannot finish however fast this machine is: a slow bus, for sure.
    with gello.lock:
        leader.zero_torque()
        state = leader.read()
        assert state is before and leader.stale_reads == 1
    leader.wait_s = 0.2
    assert leader.read() is not before  # the cycle completes once the bus answers


def test_a_dead_bus_process_is_a_bus_error_naming_the_port(rig) -> None:
    leader, _, path = rig
    pid = int(leader._block.words[PID])  # type: ignore[union-attr]
    os.kill(pid, signal.SIGKILL)
    leader._process.wait(5)  # type: ignore[union-attr]
    leader.zero_torque()
    with pytest.raises(DynamixelError, match=f"bus process for {path} ended"):
        leader.read()


def test_disconnect_zeroes_the_currents_and_leaves_no_process_or_shared_memory(
    gello_pty,
) -> None:
    gello, path = gello_pty
    leader = ProcessLeader(path, CALIBRATION, wait_s=0.2)
    leader.connect()
    leader.command_torque(np.full(7, 0.05))
    leader.read()
    assert any(_goal_current_raw(gello, i) for i in range(1, 8))
    block_name = leader._block.name  # type: ignore[union-attr]
    process = leader._process
    leader.disconnect()
    assert process is not None and process.poll() == 0
    assert all(_goal_current_raw(gello, i) == 0 for i in range(1, 9))
    assert gello.servo(1).get(Reg.TORQUE_ENABLE) == 0
    assert not os.path.exists(block_name)
    leader.close()  # idempotent, as a rig closes its bus after the leader


def test_a_port_that_does_not_exist_is_refused_at_connect_with_its_name() -> None:
    leader = ProcessLeader("/dev/does-not-exist", CALIBRATION)
    with pytest.raises(DynamixelError, match="does-not-exist"):
        leader.connect()
    assert not leader.connected


def test_a_gello_whose_servos_do_not_answer_is_refused_at_connect(gello_pty) -> None:
    gello, path = gello_pty
    gello.silence(3)
    leader = ProcessLeader(path, CALIBRATION)
    with pytest.raises(DynamixelError, match=r"\[3\] did not answer"):
        leader.connect()


def test_a_bus_slower_than_the_loop_gives_older_states_never_a_frozen_one(rig) -> None:
    leader, _, _ = rig
    leader.wait_s = 0.0  # a loop that never waits, faster than the bus can cycle
    first = leader.read()
    states = []
    for _ in range(200):
        leader.zero_torque()
        states.append(leader.read())
        time.sleep(0.0003)
    assert leader.stale_reads > 0  # the bus was behind ...
    assert states[-1].time_s > first.time_s  # ... and its states still came through
    assert len({s.time_s for s in states}) > 10


def test_a_bus_process_that_stops_cycling_is_a_bus_error_after_stale_after_s(rig) -> None:
    leader, _, path = rig
    pid = int(leader._block.words[PID])  # type: ignore[union-attr]
    leader.wait_s = 0.0
    os.kill(pid, signal.SIGSTOP)
    try:
        leader.zero_torque()
        leader.read()  # stale, not yet an error
        time.sleep(leader.stale_after_s + 0.05)
        with pytest.raises(DynamixelError, match=f"bus process for {path} completed no cycle"):
            leader.read()
    finally:
        os.kill(pid, signal.SIGCONT)


def test_ctrl_c_to_the_process_group_leaves_the_bus_to_the_loop(rig) -> None:
    leader, _, _ = rig
    pid = int(leader._block.words[PID])  # type: ignore[union-attr]
    os.kill(pid, signal.SIGINT)  # what a terminal's Ctrl-C sends the whole group
    time.sleep(0.2)
    assert leader._process.poll() is None  # type: ignore[union-attr]
    leader.zero_torque()
    leader.wait_s = 0.2
    assert leader.read() is not None and leader.cycles >= 1
