"""The SDK-based driver against the virtual GELLO, over a real pty and in-process."""

import pytest

from gelloforce.control.dynamixel.constants import OperatingMode
from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.control.dynamixel.errors import (
    CorruptPacketError,
    HardwareAlertError,
    ServoStatusError,
    ServoTimeoutError,
)

IDS = tuple(range(1, 9))


def test_scan_finds_every_servo_with_its_model(bus):
    assert bus.scan(range(1, 11)) == {**dict.fromkeys(range(1, 8), 1200), 8: 1190}


def test_one_sync_read_and_write_round_trip(bus):
    bus.scan(IDS)
    bus.set_torque(IDS, False)
    bus.set_operating_mode(IDS, OperatingMode.CURRENT)
    bus.set_torque(IDS, True)
    goals = {i: (-1) ** i * 10 * i for i in IDS}
    bus.sync_write(Reg.GOAL_CURRENT, goals)
    assert {i: bus.read(i, Reg.GOAL_CURRENT) for i in IDS} == goals  # signed read-back
    state = bus.read_state(IDS)
    assert state.ids == IDS and state.position_raw.shape == (8,)
    assert all(0 < p < 4096 for p in state.position_raw)


def test_eeprom_write_with_torque_on_is_refused_with_access_error(bus):
    bus.set_torque([3], True)
    with pytest.raises(ServoStatusError, match="servo 3: write Operating Mode=3: access error"):
        bus.write(3, Reg.OPERATING_MODE, OperatingMode.POSITION)
    bus.set_operating_mode([3], OperatingMode.POSITION)  # torque off first: accepted
    assert bus.read(3, Reg.OPERATING_MODE) == OperatingMode.POSITION


def test_corrupt_replies_are_retried_counted_then_raised(bus, gello):
    bus.scan(IDS)
    gello.corrupt_crc(5, count=1)
    bus.read_state(IDS)  # one corrupt reply: the retry succeeds
    assert bus.stats.retries >= 1 and not bus.stats.failures
    gello.corrupt_crc(5, count=10)
    with pytest.raises(
        CorruptPacketError, match="servo 5: .*corrupt status packet.*after 3 attempt"
    ):
        bus.read_state(IDS)
    assert bus.stats.failures["CorruptPacketError"] == 1
    gello.clear_faults()


def test_silent_servo_times_out_naming_its_id(bus, gello):
    bus.scan(IDS)
    gello.silence(6)
    with pytest.raises(ServoTimeoutError, match="servo 6: sync read .*timeout"):
        bus.read_state(IDS)
    with pytest.raises(ServoTimeoutError, match="servo 6: read"):
        bus.read(6, Reg.PRESENT_POSITION)
    assert bus.stats.failures_by_id[6] >= 1
    gello.unsilence(6)
    bus.read_state(IDS)


def test_brown_out_raises_a_hardware_alert_until_reboot(bus, gello):
    bus.scan(IDS)
    gello.brown_out(2)
    with pytest.raises(HardwareAlertError, match="servo 2: hardware alert: input voltage error"):
        bus.read_state(IDS)
    bus.reboot(2)
    bus.read_state(IDS)
    assert bus.read(2, Reg.TORQUE_ENABLE) == 0  # rebooted: torque off until re-enabled


def test_bus_watchdog_register_is_armed_in_20ms_units(bus):
    # 2 s, so a loaded machine cannot trip it between our packets (the register reads -1
    # once tripped).
    bus.set_bus_watchdog(IDS, 2000)
    assert {bus.read(i, Reg.BUS_WATCHDOG) for i in IDS} == {100}


@pytest.mark.parametrize("fast", [True, False])
def test_fast_and_plain_sync_read_agree_and_plain_counts_retries_per_servo(bus, gello, fast):
    bus.fast_sync_read = fast
    bus.scan(IDS)
    state = bus.read_state(IDS)
    for k, servo_id in enumerate(IDS):
        assert state.position_raw[k] == gello.servo(servo_id).get(Reg.PRESENT_POSITION)
    if not fast:
        gello.corrupt_crc(4, count=1)
        bus.read_state(IDS)
        assert bus.stats.retries_by_id[4] == 1
        gello.clear_faults()


@pytest.mark.parametrize("block_s", [0.0, None])
def test_waiting_for_a_silent_servo_sleeps_in_the_kernel_instead_of_spinning(gello, block_s):
    """The SDK's pyserial port busy-polls (timeout=0); the bus makes each wait a bounded
    blocking read, so the loop's thread leaves the CPU to the tty worker and the emulator
    while a reply is on its way. Measured as the reading thread's own CPU time."""
    import time

    from gelloforce.control.dynamixel.bus import READ_BLOCK_S, DynamixelBus
    from gelloforce.sim.transports import PtyTransport

    with PtyTransport(gello) as transport:
        kwargs = {} if block_s is None else {"read_block_s": block_s}
        with DynamixelBus.open(transport.device_path, 4_000_000, retries=2, **kwargs) as bus:
            assert bus.port.ser.timeout == (READ_BLOCK_S if block_s is None else 0.0)
            bus.scan(IDS)
            gello.silence(6)
            wall0, cpu0 = time.perf_counter(), time.thread_time()
            with pytest.raises(ServoTimeoutError, match="servo 6"):
                bus.read(6, Reg.PRESENT_POSITION)
            wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
            gello.unsilence(6)
            assert bus.read(6, Reg.TORQUE_ENABLE) in (0, 1)  # answers again at once
    busy_fraction = cpu / wall
    if block_s is None:
        assert busy_fraction < 0.25, f"the read spun for {cpu * 1e3:.0f} of {wall * 1e3:.0f} ms"
    else:
        assert busy_fraction > 0.25, "baseline: the SDK's own read should spin"


def test_negative_read_block_is_refused():
    from gelloforce.control.dynamixel.bus import DynamixelBus

    with pytest.raises(ValueError, match="read_block_s"):
        DynamixelBus.open("/dev/null", read_block_s=-1)
