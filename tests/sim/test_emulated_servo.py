"""Control-table rules of one emulated servo, checked against the X-series e-manual semantics."""

from __future__ import annotations

import pytest

from gelloforce.control.dynamixel.constants import HardwareError, StatusError
from gelloforce.control.dynamixel.control_table import Reg, control_table
from gelloforce.control.dynamixel.servo_specs import servo_spec
from gelloforce.sim.emulated_servo import BUS_WATCHDOG_UNIT_S, EmulatedServo

XL330_M288 = 1200
XM430_W350 = 1020
TABLE = control_table(XL330_M288)


def _addr(name: str) -> int:
    return TABLE[name].address


def _le(value: int, size: int) -> bytes:
    return value.to_bytes(size, "little", signed=True)


@pytest.mark.parametrize("model", [XL330_M288, 1190, 1220, XM430_W350])
def test_factory_defaults(model: int) -> None:
    servo = EmulatedServo(5, model, baud_rate_value=6)
    assert servo.get(Reg.MODEL_NUMBER) == model
    assert servo.get(Reg.ID) == 5
    assert servo.get(Reg.BAUD_RATE) == 6 and servo.baud_rate_bps == 4_000_000
    assert servo.get(Reg.OPERATING_MODE) == 3
    assert servo.get(Reg.CURRENT_LIMIT) == servo_spec(model).default_current_limit_raw
    assert servo.get(Reg.MAX_POSITION_LIMIT) == 4095 and servo.get(Reg.MIN_POSITION_LIMIT) == 0
    assert servo.get(Reg.STATUS_RETURN_LEVEL) == 2
    assert servo.get(Reg.RETURN_DELAY_TIME) == 250
    assert servo.get(Reg.BUS_WATCHDOG) == 0
    assert not servo.torque_enabled


def test_eeprom_refused_while_torque_on() -> None:
    servo = EmulatedServo(1, XL330_M288)
    assert servo.write(_addr(Reg.OPERATING_MODE), b"\x00") == StatusError.NONE
    assert servo.write(_addr(Reg.TORQUE_ENABLE), b"\x01") == StatusError.NONE
    assert servo.write(_addr(Reg.OPERATING_MODE), b"\x05") == StatusError.ACCESS
    assert servo.get(Reg.OPERATING_MODE) == 0
    # RAM stays writable.
    assert servo.write(_addr(Reg.GOAL_CURRENT), _le(-100, 2)) == StatusError.NONE
    assert servo.get(Reg.GOAL_CURRENT) == -100


def test_read_only_registers_refuse_writes() -> None:
    servo = EmulatedServo(1, XL330_M288)
    for name in (Reg.MODEL_NUMBER, Reg.PRESENT_POSITION, Reg.HARDWARE_ERROR_STATUS):
        reg = TABLE[name]
        assert servo.write(reg.address, bytes(reg.size)) == StatusError.ACCESS
    assert servo.get(Reg.MODEL_NUMBER) == XL330_M288


@pytest.mark.parametrize(
    "mode, expected",
    [
        (0, StatusError.NONE),
        (2, StatusError.DATA_RANGE),
        (5, StatusError.NONE),
        (7, StatusError.DATA_RANGE),
        (16, StatusError.NONE),
    ],
)
def test_operating_mode_range(mode: int, expected: StatusError) -> None:
    assert EmulatedServo(1, XL330_M288).write(_addr(Reg.OPERATING_MODE), bytes((mode,))) == expected


def test_goal_current_beyond_current_limit_is_refused_not_clipped() -> None:
    servo = EmulatedServo(1, XL330_M288)
    limit = servo.get(Reg.CURRENT_LIMIT)
    assert servo.write(_addr(Reg.GOAL_CURRENT), _le(limit, 2)) == StatusError.NONE
    assert servo.write(_addr(Reg.GOAL_CURRENT), _le(-limit - 1, 2)) == StatusError.DATA_LIMIT
    assert servo.get(Reg.GOAL_CURRENT) == limit
    # Lowering the limit below the goal is allowed; the next goal write is checked against it.
    assert servo.write(_addr(Reg.CURRENT_LIMIT), _le(200, 2)) == StatusError.NONE
    assert servo.write(_addr(Reg.GOAL_CURRENT), _le(201, 2)) == StatusError.DATA_LIMIT


def test_goal_position_limits_apply_in_position_mode_only() -> None:
    servo = EmulatedServo(1, XL330_M288)
    assert servo.write(_addr(Reg.MAX_POSITION_LIMIT), _le(3000, 4)) == StatusError.NONE
    assert servo.write(_addr(Reg.GOAL_POSITION), _le(3001, 4)) == StatusError.DATA_LIMIT
    assert servo.write(_addr(Reg.OPERATING_MODE), b"\x05") == StatusError.NONE
    assert servo.write(_addr(Reg.GOAL_POSITION), _le(9000, 4)) == StatusError.NONE


def test_partial_register_write_is_a_length_error() -> None:
    servo = EmulatedServo(1, XL330_M288)
    assert servo.write(_addr(Reg.GOAL_POSITION), b"\x10\x00") == StatusError.DATA_LENGTH
    assert servo.write(_addr(Reg.GOAL_POSITION) + 1, b"\x10\x00\x00") == StatusError.DATA_LENGTH
    assert servo.write(0, b"") == StatusError.DATA_LENGTH
    assert servo.write(len(servo.memory), b"\x00") == StatusError.ACCESS


def test_multi_register_write_is_atomic() -> None:
    servo = EmulatedServo(1, XL330_M288)
    start, length = TABLE.block(Reg.GOAL_PWM, Reg.GOAL_CURRENT)
    too_much = _le(100, 2) + _le(5000, 2)  # PWM fine, current beyond the limit
    assert servo.write(start, too_much) == StatusError.DATA_LIMIT
    assert servo.get(Reg.GOAL_PWM) == 885  # untouched
    assert servo.write(start, _le(100, 2) + _le(50, 2)) == StatusError.NONE
    assert (servo.get(Reg.GOAL_PWM), servo.get(Reg.GOAL_CURRENT)) == (100, 50)
    assert length == 4


def test_torque_on_copies_present_position_into_goal() -> None:
    servo = EmulatedServo(1, XL330_M288)
    servo.poke(Reg.PRESENT_POSITION, 1234)
    servo.write(_addr(Reg.TORQUE_ENABLE), b"\x01")
    assert servo.get(Reg.GOAL_POSITION) == 1234


def test_bus_watchdog_trips_and_freezes_goals_until_cleared() -> None:
    servo = EmulatedServo(1, XL330_M288)
    assert servo.write(_addr(Reg.BUS_WATCHDOG), b"\x05", now_s=1.0) == StatusError.NONE  # 100 ms
    servo.update_watchdog(1.0 + 5 * BUS_WATCHDOG_UNIT_S - 0.001)
    assert not servo.watchdog_error
    servo.update_watchdog(1.0 + 5 * BUS_WATCHDOG_UNIT_S + 0.001)
    assert servo.watchdog_error and servo.get(Reg.BUS_WATCHDOG) == -1
    assert servo.write(_addr(Reg.GOAL_CURRENT), _le(10, 2)) == StatusError.DATA_RANGE
    assert servo.write(_addr(Reg.BUS_WATCHDOG), b"\x00", now_s=2.0) == StatusError.NONE
    assert not servo.watchdog_error
    assert servo.write(_addr(Reg.GOAL_CURRENT), _le(10, 2)) == StatusError.NONE


def test_contact_keeps_watchdog_fed() -> None:
    servo = EmulatedServo(1, XL330_M288)
    servo.write(_addr(Reg.BUS_WATCHDOG), b"\x01", now_s=0.0)  # 20 ms
    for k in range(1, 50):
        servo.contact(k * 0.01)
        servo.update_watchdog(k * 0.01 + 0.005)
    assert not servo.watchdog_error


def test_hardware_error_blocks_torque_until_reboot_which_keeps_eeprom() -> None:
    servo = EmulatedServo(1, XL330_M288)
    servo.write(_addr(Reg.OPERATING_MODE), b"\x00")
    servo.write(_addr(Reg.TORQUE_ENABLE), b"\x01")
    servo.write(_addr(Reg.GOAL_CURRENT), _le(30, 2))
    servo.raise_hardware_error(HardwareError.INPUT_VOLTAGE, force_torque_off=True)
    assert not servo.torque_enabled and servo.hardware_error_status == HardwareError.INPUT_VOLTAGE
    assert servo.write(_addr(Reg.TORQUE_ENABLE), b"\x01") == StatusError.RESULT_FAIL
    servo.reboot()
    assert servo.hardware_error_status == 0
    assert servo.get(Reg.OPERATING_MODE) == 0  # EEPROM survives a reboot
    assert servo.get(Reg.GOAL_CURRENT) == 0  # RAM does not
    assert servo.write(_addr(Reg.TORQUE_ENABLE), b"\x01") == StatusError.NONE


def test_shutdown_mask_decides_torque_off_for_other_errors() -> None:
    servo = EmulatedServo(1, XL330_M288)
    servo.write(_addr(Reg.TORQUE_ENABLE), b"\x01")
    servo.raise_hardware_error(HardwareError.INPUT_VOLTAGE)  # not in the default Shutdown mask
    assert servo.torque_enabled


def test_bad_constructor_arguments() -> None:
    with pytest.raises(ValueError, match="servo id"):
        EmulatedServo(300, XL330_M288)
    with pytest.raises(ValueError, match="baud_rate_value"):
        EmulatedServo(1, XL330_M288, baud_rate_value=9)
    with pytest.raises(LookupError, match="4242"):
        EmulatedServo(1, 4242)
