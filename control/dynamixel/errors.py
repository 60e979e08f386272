"""Typed Dynamixel errors that name the servo and decode the protocol's error bits.

A raw ``-3001`` or ``error=0x87`` helps nobody at the bench. Every failure the driver
raises says which servo ID, which operation, and what the bits mean in the words of the
ROBOTIS e-manual, so an operator can tell a loose cable from an overloaded motor.
"""

from __future__ import annotations

from dynamixel_sdk import (
    COMM_NOT_AVAILABLE,
    COMM_PORT_BUSY,
    COMM_RX_CORRUPT,
    COMM_RX_FAIL,
    COMM_RX_TIMEOUT,
    COMM_TX_ERROR,
    COMM_TX_FAIL,
)

from gelloforce.control.dynamixel.constants import ALERT_BIT, HardwareError, StatusError

#: The result codes of a status packet's error byte, as the e-manual names them.
STATUS_ERROR_CODES: dict[int, str] = {
    int(code): code.description for code in StatusError if code is not StatusError.NONE
}
#: Hardware Error Status (register 70) bit number -> name.
HARDWARE_ERROR_BITS: dict[int, str] = {
    flag.value.bit_length() - 1: flag.description for flag in HardwareError
}

COMM_RESULT_NAMES: dict[int, str] = {
    COMM_PORT_BUSY: "port busy",
    COMM_TX_FAIL: "transmit failed",
    COMM_RX_FAIL: "receive failed",
    COMM_TX_ERROR: "incorrect instruction packet",
    COMM_RX_TIMEOUT: "timeout (no status packet)",
    COMM_RX_CORRUPT: "corrupt status packet (CRC or framing)",
    COMM_NOT_AVAILABLE: "not available",
}


def decode_status_error(error: int) -> list[str]:
    """Human-readable names of the bits set in a status packet's error byte."""
    names = []
    code = error & ~ALERT_BIT
    if code:
        names.append(STATUS_ERROR_CODES.get(code, f"unknown error code {code:#04x}"))
    if error & ALERT_BIT:
        names.append("hardware alert")
    return names


def decode_hardware_error(status: int) -> list[str]:
    """Names of the bits set in Hardware Error Status."""
    return [name for bit, name in HARDWARE_ERROR_BITS.items() if status & (1 << bit)]


class DynamixelError(Exception):
    """Base class: something went wrong talking to servo ``servo_id``."""

    def __init__(self, servo_id: int | None, operation: str, detail: str) -> None:
        who = f"servo {servo_id}" if servo_id is not None else "bus"
        super().__init__(f"{who}: {operation}: {detail}")
        self.servo_id = servo_id
        self.operation = operation
        self.detail = detail


class CommunicationError(DynamixelError):
    """The packet exchange itself failed (SDK ``COMM_*`` result other than success)."""

    def __init__(self, servo_id: int | None, operation: str, result: int, attempts: int) -> None:
        name = COMM_RESULT_NAMES.get(result, f"result {result}")
        super().__init__(servo_id, operation, f"{name} after {attempts} attempt(s)")
        self.result = result
        self.attempts = attempts


class ServoTimeoutError(CommunicationError):
    """No status packet came back: the servo is unpowered, unplugged or on another baud."""


class CorruptPacketError(CommunicationError):
    """A status packet arrived but failed its CRC or framing: noise or a bad cable."""


class ServoStatusError(DynamixelError):
    """The servo answered, but its status error byte reports a failure."""

    def __init__(self, servo_id: int, operation: str, error: int) -> None:
        super().__init__(servo_id, operation, ", ".join(decode_status_error(error)))
        self.error = error

    @property
    def bits(self) -> list[str]:
        return decode_status_error(self.error)


class HardwareAlertError(DynamixelError):
    """The servo raised its Alert flag; Hardware Error Status says why. Needs a reboot."""

    def __init__(self, servo_id: int, hardware_status: int) -> None:
        names = decode_hardware_error(hardware_status) or [f"status {hardware_status:#04x}"]
        super().__init__(servo_id, "hardware alert", ", ".join(names) + " (reboot to clear)")
        self.hardware_status = hardware_status


def communication_error(
    servo_id: int | None, operation: str, result: int, attempts: int
) -> CommunicationError:
    """The most specific :class:`CommunicationError` subclass for an SDK result code."""
    cls: type[CommunicationError] = CommunicationError
    if result == COMM_RX_TIMEOUT:
        cls = ServoTimeoutError
    elif result == COMM_RX_CORRUPT:
        cls = CorruptPacketError
    return cls(servo_id, operation, result, attempts)
