"""The unmodified official SDK against the virtual GELLO, over the pty and the in-process port."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

import dynamixel_sdk as sdk
import pytest

from gelloforce.control.dynamixel.constants import ALERT_BIT, StatusError
from gelloforce.control.dynamixel.control_table import Reg, control_table
from gelloforce.sim.transports import InProcessPort, PtyTransport
from gelloforce.sim.virtual_gello import VirtualGello, VirtualGelloConfig
from tests.sim.sdk_port import PatientPortHandler

pytestmark = pytest.mark.timeout(60)

BAUD = 4_000_000
#: One XM430-W350 in the chain, to check per-ID models and the 2.69 mA current unit.
MODELS = (1200, 1200, 1200, 1200, 1200, 1200, 1020, 1190)
IDS = tuple(range(1, 9))
XL = control_table(1200)


@dataclass
class Link:
    gello: VirtualGello
    port: sdk.PortHandler | InProcessPort
    ph: sdk.Protocol2PacketHandler


@pytest.fixture(params=["inprocess", "pty"])
def link(request: pytest.FixtureRequest) -> Iterator[Link]:
    gello = VirtualGello(VirtualGelloConfig(model_numbers=MODELS, baud_rate_bps=BAUD))
    ph = sdk.PacketHandler(2.0)
    if request.param == "inprocess":
        port = InProcessPort(gello)
        assert port.openPort() and port.setBaudRate(BAUD)
        yield Link(gello, port, ph)
        return
    with PtyTransport(gello, realtime_physics=False) as transport:
        port = PatientPortHandler(transport.device_path)
        assert port.openPort()
        assert port.setBaudRate(57600)  # a standard termios speed works on a pty ...
        assert port.setBaudRate(BAUD)  # ... and so does 4 Mbps (B4000000), no custom ioctl
        yield Link(gello, port, ph)
        port.closePort()
        assert transport.error is None


def _addr(name: str) -> int:
    return XL[name].address


def test_ping_every_servo_reports_its_model(link: Link) -> None:
    for servo_id, model in zip(IDS, MODELS, strict=True):
        assert link.ph.ping(link.port, servo_id) == (model, sdk.COMM_SUCCESS, 0)
    _, result, _ = link.ph.ping(link.port, 42)
    assert result == sdk.COMM_RX_TIMEOUT


def test_broadcast_ping_lists_the_chain(link: Link) -> None:
    found, result = link.ph.broadcastPing(link.port)
    assert result == sdk.COMM_SUCCESS
    assert {i: v[0] for i, v in found.items()} == dict(zip(IDS, MODELS, strict=True))
    assert all(v[1] == 52 for v in found.values())


def test_read_write_1_2_4_bytes(link: Link) -> None:
    ph, port = link.ph, link.port
    assert ph.write1ByteTxRx(port, 2, _addr(Reg.LED), 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 2, _addr(Reg.LED)) == (1, sdk.COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 2, _addr(Reg.POSITION_P_GAIN), 640) == (sdk.COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 2, _addr(Reg.POSITION_P_GAIN)) == (640, sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 2, _addr("Profile Velocity"), 70000) == (sdk.COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 2, _addr("Profile Velocity")) == (70000, sdk.COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 7, _addr(Reg.MODEL_NUMBER)) == (1020, sdk.COMM_SUCCESS, 0)


def test_sync_read_present_block_matches_emulator(link: Link) -> None:
    start, length = XL.block(Reg.PRESENT_CURRENT, Reg.PRESENT_POSITION)
    group = sdk.GroupSyncRead(link.port, link.ph, start, length)
    for servo_id in IDS:
        assert group.addParam(servo_id)
    assert group.txRxPacket() == sdk.COMM_SUCCESS
    position = XL[Reg.PRESENT_POSITION]
    for servo_id in IDS:
        assert group.isAvailable(servo_id, position.address, position.size)
        raw = group.getData(servo_id, position.address, position.size)
        assert raw == link.gello.servo(servo_id).get(Reg.PRESENT_POSITION) & 0xFFFFFFFF


def test_sync_write_goal_currents_then_read_back(link: Link) -> None:
    ph, port = link.ph, link.port
    for servo_id in IDS:
        assert ph.write1ByteTxRx(port, servo_id, _addr(Reg.OPERATING_MODE), 0) == (
            sdk.COMM_SUCCESS,
            0,
        )
    goal = XL[Reg.GOAL_CURRENT]
    group = sdk.GroupSyncWrite(port, ph, goal.address, goal.size)
    currents = {servo_id: 10 * servo_id - 45 for servo_id in IDS}
    for servo_id, current in currents.items():
        assert group.addParam(servo_id, list((current & 0xFFFF).to_bytes(2, "little")))
    assert group.txPacket() == sdk.COMM_SUCCESS
    for servo_id, current in currents.items():
        raw, result, error = ph.read2ByteTxRx(port, servo_id, goal.address)
        assert (result, error) == (sdk.COMM_SUCCESS, 0)
        assert raw == current & 0xFFFF


def test_eeprom_write_refused_with_torque_on(link: Link) -> None:
    ph, port = link.ph, link.port
    assert ph.write1ByteTxRx(port, 3, _addr(Reg.TORQUE_ENABLE), 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 3, _addr(Reg.OPERATING_MODE), 0) == (
        sdk.COMM_SUCCESS,
        StatusError.ACCESS,
    )
    assert ph.read1ByteTxRx(port, 3, _addr(Reg.OPERATING_MODE)) == (3, sdk.COMM_SUCCESS, 0)


def test_goal_current_over_limit_reports_data_limit(link: Link) -> None:
    ph, port = link.ph, link.port
    assert ph.write2ByteTxRx(port, 1, _addr(Reg.GOAL_CURRENT), 5000) == (
        sdk.COMM_SUCCESS,
        StatusError.DATA_LIMIT,
    )


def test_corrupted_reply_is_a_crc_failure(link: Link) -> None:
    link.gello.corrupt_crc(4, count=1)
    assert link.ph.ping(link.port, 4)[1] == sdk.COMM_RX_CORRUPT
    assert link.ph.ping(link.port, 4) == (1200, sdk.COMM_SUCCESS, 0)


def test_silent_servo_times_out_and_breaks_the_sync_read(link: Link) -> None:
    link.gello.silence(5)
    assert link.ph.ping(link.port, 5)[1] == sdk.COMM_RX_TIMEOUT
    group = sdk.GroupSyncRead(
        link.port, link.ph, *XL.block(Reg.PRESENT_CURRENT, Reg.PRESENT_POSITION)
    )
    for servo_id in IDS:
        group.addParam(servo_id)
    assert group.txRxPacket() == sdk.COMM_RX_TIMEOUT
    link.gello.unsilence(5)
    assert group.txRxPacket() == sdk.COMM_SUCCESS


def test_dropped_reply_times_out_once(link: Link) -> None:
    link.gello.drop_replies(6, count=1)
    assert link.ph.ping(link.port, 6)[1] == sdk.COMM_RX_TIMEOUT
    assert link.ph.ping(link.port, 6)[1] == sdk.COMM_SUCCESS


def test_brown_out_sets_alert_until_reboot(link: Link) -> None:
    ph, port = link.ph, link.port
    assert ph.write1ByteTxRx(port, 2, _addr(Reg.TORQUE_ENABLE), 1) == (sdk.COMM_SUCCESS, 0)
    link.gello.brown_out(2)
    value, result, error = ph.read1ByteTxRx(port, 2, _addr(Reg.HARDWARE_ERROR_STATUS))
    assert result == sdk.COMM_SUCCESS and error & ALERT_BIT and value == 0x01
    assert ph.read1ByteTxRx(port, 2, _addr(Reg.TORQUE_ENABLE))[0] == 0
    assert ph.ping(port, 2)[2] & ALERT_BIT
    assert ph.reboot(port, 2) == (sdk.COMM_SUCCESS, ALERT_BIT)  # replied before restarting
    assert ph.ping(port, 2) == (1200, sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 2, _addr(Reg.HARDWARE_ERROR_STATUS)) == (0, sdk.COMM_SUCCESS, 0)


def test_host_at_the_wrong_baud_rate_hears_nothing(link: Link) -> None:
    assert link.port.setBaudRate(57600)
    assert link.ph.ping(link.port, 1)[1] == sdk.COMM_RX_TIMEOUT
    assert link.port.setBaudRate(BAUD)
    assert link.ph.ping(link.port, 1)[1] == sdk.COMM_SUCCESS


def test_bulk_read_mixed_addresses(link: Link) -> None:
    group = sdk.GroupBulkRead(link.port, link.ph)
    assert group.addParam(1, _addr(Reg.PRESENT_POSITION), 4)
    assert group.addParam(7, _addr(Reg.MODEL_NUMBER), 2)
    assert group.txRxPacket() == sdk.COMM_SUCCESS
    assert group.getData(7, _addr(Reg.MODEL_NUMBER), 2) == 1020
    assert group.getData(1, _addr(Reg.PRESENT_POSITION), 4) == link.gello.servo(1).get(
        Reg.PRESENT_POSITION
    )


def test_fast_sync_read(link: Link) -> None:
    start, length = XL.block(Reg.PRESENT_CURRENT, Reg.PRESENT_POSITION)
    group = sdk.GroupSyncRead(link.port, link.ph, start, length)
    for servo_id in IDS:
        group.addParam(servo_id)
    assert group.fastSyncRead() == sdk.COMM_SUCCESS
    position = XL[Reg.PRESENT_POSITION]
    for servo_id in IDS:
        expected = link.gello.servo(servo_id).get(Reg.PRESENT_POSITION)
        assert group.getData(servo_id, position.address, position.size) == expected


def test_in_process_timeouts_cost_no_wall_clock_time() -> None:
    gello = VirtualGello(VirtualGelloConfig(baud_rate_bps=BAUD))
    port = InProcessPort(gello)
    port.openPort()
    port.setBaudRate(BAUD)
    gello.silence(1)
    start = gello.time_s
    for _ in range(100):
        assert sdk.PacketHandler(2.0).ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
    assert gello.time_s == start  # the virtual clock never moved: nothing slept


def test_pty_realtime_physics_moves_the_arm() -> None:
    gello = VirtualGello(VirtualGelloConfig(baud_rate_bps=BAUD))
    target = gello.true_joint_positions()
    target[0] += 0.3
    gello.hand.set_target(target)
    with PtyTransport(gello, realtime_physics=True) as transport:
        port = PatientPortHandler(transport.device_path)
        port.openPort()
        port.setBaudRate(BAUD)
        ph = sdk.PacketHandler(2.0)
        first = ph.read4ByteTxRx(port, 1, _addr(Reg.PRESENT_POSITION))[0]
        deadline = gello.time_s + 5.0
        moved = first
        while gello.time_s < deadline and abs(moved - first) < 100:
            moved = ph.read4ByteTxRx(port, 1, _addr(Reg.PRESENT_POSITION))[0]
        port.closePort()
    assert moved - first >= 100  # the hand pulled joint 1 in the + direction


@pytest.mark.parametrize("reply_first", [True, False])
def test_pty_reply_first_steps_after_a_read_and_before_a_write(reply_first: bool) -> None:
    """A read is answered from the registers, then the physics steps; a write steps first.

    The step's cost then stays off the host's critical path for reads (the host waits for
    their reply), while a new goal still never acts on time before it arrived.
    """
    gello = VirtualGello(VirtualGelloConfig(baud_rate_bps=BAUD))
    handled_at_step: list[int] = []
    step = gello.step

    def recording_step(dt_s: float) -> None:
        handled_at_step.append(transport.packets_handled)
        step(dt_s)

    gello.step = recording_step  # type: ignore[method-assign]
    # Only the responder steps (the background thread's period is longer than the test).
    with PtyTransport(gello, physics_period_s=60.0, reply_first=reply_first) as transport:
        port = PatientPortHandler(transport.device_path)
        assert port.openPort() and port.setBaudRate(BAUD)
        ph = sdk.PacketHandler(2.0)
        time.sleep(0.01)  # more than one physics step of time to catch up on
        assert ph.read4ByteTxRx(port, 1, _addr(Reg.PRESENT_POSITION))[1] == sdk.COMM_SUCCESS
        time.sleep(0.01)
        assert ph.write1ByteTxOnly(port, 1, _addr(Reg.LED), 1) == sdk.COMM_SUCCESS
        deadline = time.monotonic() + 5.0
        while transport.packets_handled < 2 and time.monotonic() < deadline:
            time.sleep(0.001)
        port.closePort()
    assert transport.error is None
    read_step = 1 if reply_first else 0  # after the read's reply, or before it
    assert handled_at_step == [read_step, 1]  # the write: always stepped before handling
