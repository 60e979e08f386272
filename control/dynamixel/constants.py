"""The Dynamixel values that mean something, defined once for the driver and the emulator.

The driver (``control/dynamixel/``), the doctor, the leader and the virtual GELLO
(``sim/``) all speak in these: a servo's operating mode, the Baud Rate register's
values, the error byte of a Protocol 2.0 status packet and the bits of Hardware Error
Status. Values and wording follow the ROBOTIS e-manual of the X-series (XL330, XC330,
XM430: the servos a GELLO is built from); the control table's register addresses come
from the SDK's own files (``control_table.py``).
"""

from __future__ import annotations

from enum import IntEnum, IntFlag


class OperatingMode(IntEnum):
    """Operating Mode (register 11): what Goal the servo follows."""

    CURRENT = 0
    """Goal Current only: the mode of force feedback (the leader's joints)."""
    VELOCITY = 1
    """Goal Velocity."""
    POSITION = 3
    """Goal Position within one turn (the factory default)."""
    EXTENDED_POSITION = 4
    """Goal Position over +-256 turns."""
    CURRENT_BASED_POSITION = 5
    """Goal Position with the current bounded by Goal Current (GELLO's trigger spring)."""
    PWM = 16
    """Goal PWM: the voltage, no control loop."""

    @property
    def label(self) -> str:
        """The mode as the e-manual and the doctor name it."""
        return _MODE_LABELS[self]


_MODE_LABELS = {
    OperatingMode.CURRENT: "current",
    OperatingMode.VELOCITY: "velocity",
    OperatingMode.POSITION: "position",
    OperatingMode.EXTENDED_POSITION: "extended position",
    OperatingMode.CURRENT_BASED_POSITION: "current-based position",
    OperatingMode.PWM: "PWM",
}


#: Baud Rate register (8) value -> bits per second.
BAUD_RATE_BPS: dict[int, int] = {
    0: 9_600,
    1: 57_600,
    2: 115_200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}
#: Bits per second -> Baud Rate register value.
BAUD_RATE_VALUE: dict[int, int] = {bps: value for value, bps in BAUD_RATE_BPS.items()}
#: The bus speed GELLO's servos are set to and opened at unless told (``gelloforce
#: leader doctor`` recommends it; the servos leave the factory at 57 600). One read of
#: eight servos' state then fits a fraction of a 20 ms tick.
GELLO_BAUD_BPS = 4_000_000


class StatusError(IntEnum):
    """The result code in bits 0..6 of a status packet's error byte."""

    NONE = 0x00
    RESULT_FAIL = 0x01
    """The instruction failed."""
    INSTRUCTION = 0x02
    """Undefined instruction, or an Action without a Reg Write before it."""
    CRC = 0x03
    DATA_RANGE = 0x04
    """The value is outside the register's range."""
    DATA_LENGTH = 0x05
    DATA_LIMIT = 0x06
    """The value is beyond a limit register (Current Limit, Position Limits, ...)."""
    ACCESS = 0x07
    """Read-only or EEPROM-with-torque-on register, or an undefined address."""

    @property
    def description(self) -> str:
        return _STATUS_ERROR_TEXT[self]


_STATUS_ERROR_TEXT = {
    StatusError.NONE: "no error",
    StatusError.RESULT_FAIL: "result fail",
    StatusError.INSTRUCTION: "instruction error",
    StatusError.CRC: "CRC error",
    StatusError.DATA_RANGE: "data range error",
    StatusError.DATA_LENGTH: "data length error",
    StatusError.DATA_LIMIT: "data limit error",
    StatusError.ACCESS: "access error",
}

#: Bit 7 of the error byte (the Alert flag): the servo's Hardware Error Status is not 0.
ALERT_BIT = 0x80


class HardwareError(IntFlag):
    """Hardware Error Status (register 70) bits; also the Shutdown (63) mask."""

    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    ENCODER = 0x08
    """Motor encoder error."""
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20

    @property
    def description(self) -> str:
        """``input voltage error``, ``motor encoder error``, ... (one bit)."""
        if self is HardwareError.ENCODER:
            return "motor encoder error"
        return f"{(self.name or '').lower().replace('_', ' ')} error"
