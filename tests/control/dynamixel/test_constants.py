"""control/dynamixel/constants.py is the one definition the driver and the emulator share."""

from __future__ import annotations

from gelloforce.control.dynamixel.constants import (
    ALERT_BIT,
    BAUD_RATE_BPS,
    BAUD_RATE_VALUE,
    HardwareError,
    OperatingMode,
    StatusError,
)
from gelloforce.control.dynamixel.errors import decode_hardware_error, decode_status_error
from gelloforce.sim.emulated_servo import OPERATING_MODES
from gelloforce.sim.transports import SDK_BAUD_RATES


def test_error_bits_read_as_the_e_manual_names_them():
    assert decode_status_error(StatusError.DATA_LIMIT | ALERT_BIT) == [
        "data limit error",
        "hardware alert",
    ]
    status = HardwareError.OVERLOAD | HardwareError.ENCODER | HardwareError.INPUT_VOLTAGE
    assert decode_hardware_error(int(status)) == [
        "input voltage error",
        "motor encoder error",
        "overload error",
    ]


def test_the_emulator_accepts_exactly_the_operating_modes_the_driver_knows():
    assert {int(m) for m in OperatingMode} == OPERATING_MODES == {0, 1, 3, 4, 5, 16}
    assert OperatingMode.CURRENT_BASED_POSITION.label == "current-based position"


def test_every_register_baud_rate_up_to_4_mbps_is_one_the_sdk_can_open():
    # 4.5 Mbps is a register value the SDK's Linux port cannot open (no termios speed).
    assert set(BAUD_RATE_BPS.values()) - SDK_BAUD_RATES == {4_500_000}
    assert all(BAUD_RATE_BPS[v] == bps for bps, v in BAUD_RATE_VALUE.items())
