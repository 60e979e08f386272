"""One emulated X-series Dynamixel: its control table in a bytearray and the firmware's rules.

Addresses and sizes come from the SDK's `.model` files (``control.dynamixel.control_table``),
so the emulator and the client driver cannot disagree about where a register lives. The
rules are the ones the ROBOTIS X-series e-manuals state and the SDK reports:

- a write must cover whole registers (else Data Length Error 0x05);
- read-only registers (Model Number, Present *, Hardware Error Status, ...) refuse writes
  with Access Error 0x07, and so does the EEPROM area (address < 64) while Torque Enable = 1;
- values outside a register's range get Data Range Error 0x04 (Operating Mode not in
  {0, 1, 3, 4, 5, 16}, Torque Enable not 0/1, ...);
- values beyond a *limit register* get Data Limit Error 0x06 and are not written:
  |Goal Current| > Current Limit, |Goal Velocity| > Velocity Limit, Goal Position outside
  Min/Max Position Limit in position mode (3). The firmware refuses rather than clips
  (users of XM430s report exactly this error), so a driver must clip before it writes;
- a whole write is validated before any byte changes (no half-applied multi-register write).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from gelloforce.control.dynamixel.constants import (
    BAUD_RATE_BPS,
    HardwareError,
    OperatingMode,
    StatusError,
)
from gelloforce.control.dynamixel.control_table import (
    SIGNED_REGISTERS,
    ControlTable,
    Reg,
    Register,
    control_table,
)
from gelloforce.control.dynamixel.servo_specs import ServoSpec, servo_spec
from gelloforce.sim.dxl_protocol import MAX_SERVO_ID

#: Registers the firmware treats as read-only (names as in the `.model` files).
READ_ONLY_REGISTERS: frozenset[str] = frozenset(
    {
        Reg.MODEL_NUMBER,
        "Model Information",
        Reg.FIRMWARE_VERSION,
        "Registered Instruction",
        Reg.HARDWARE_ERROR_STATUS,
        "Realtime Tick",
        Reg.MOVING,
        "Moving Status",
        Reg.PRESENT_PWM,
        Reg.PRESENT_CURRENT,
        Reg.PRESENT_VELOCITY,
        Reg.PRESENT_POSITION,
        "Velocity Trajectory",
        "Position Trajectory",
        Reg.PRESENT_INPUT_VOLTAGE,
        Reg.PRESENT_TEMPERATURE,
        "Backup Ready",
    }
)


#: Goal registers frozen (Data Range Error on write) while a Bus Watchdog error is latched.
GOAL_REGISTERS: frozenset[str] = frozenset(
    {Reg.GOAL_PWM, Reg.GOAL_CURRENT, Reg.GOAL_VELOCITY, Reg.GOAL_POSITION}
)

#: Operating Mode values the X-series accept.
OPERATING_MODES: frozenset[int] = frozenset(int(mode) for mode in OperatingMode)

#: Bus Watchdog LSB.
BUS_WATCHDOG_UNIT_S = 0.020

#: Factory defaults that do not depend on the model (X-series e-manuals).
_COMMON_DEFAULTS: dict[str, int] = {
    "Model Information": 0,
    Reg.RETURN_DELAY_TIME: 250,
    Reg.DRIVE_MODE: 0,
    Reg.OPERATING_MODE: OperatingMode.POSITION,
    "Secondary(Shadow) ID": 255,
    "Protocol Type": 2,
    Reg.HOMING_OFFSET: 0,
    "Moving Threshold": 10,
    "Temperature Limit": 70,
    "PWM Limit": 885,
    Reg.VELOCITY_LIMIT: 445,
    Reg.MAX_POSITION_LIMIT: 4095,
    Reg.MIN_POSITION_LIMIT: 0,
    "PWM Slope": 140,
    Reg.SHUTDOWN: HardwareError.OVERHEATING
    | HardwareError.ELECTRICAL_SHOCK
    | HardwareError.OVERLOAD,
    Reg.TORQUE_ENABLE: 0,
    Reg.LED: 0,
    Reg.STATUS_RETURN_LEVEL: 2,
    Reg.HARDWARE_ERROR_STATUS: 0,
    "Velocity I Gain": 1600,
    "Velocity P Gain": 180,
    Reg.POSITION_D_GAIN: 0,
    Reg.POSITION_I_GAIN: 0,
    Reg.POSITION_P_GAIN: 400,
    Reg.BUS_WATCHDOG: 0,
    # Goal Current boots at 0 here, so enabling torque in current mode never applies
    # current the host did not ask for (documented in docs/virtual_gello.md).
    Reg.GOAL_CURRENT: 0,
    Reg.GOAL_VELOCITY: 0,
    Reg.PRESENT_TEMPERATURE: 30,
}

#: Nominal supply per model (0.1 V LSB): XL330s run at 5 V, the others at 12 V.
_NOMINAL_VOLTAGE_DV: dict[int, int] = {1200: 50, 1190: 50, 1220: 120, 1240: 50, 1020: 120}


@dataclass(frozen=True, slots=True)
class _WriteSpan:
    """Precomputed view of one (address, length) write on one model."""

    registers: tuple[Register, ...]
    partial: bool
    eeprom: bool


class _TableView(Protocol):
    """What a validator may look at: register values and the model's spec."""

    spec: ServoSpec

    def get(self, name: str) -> int: ...


Validator = Callable[[_TableView, int], StatusError]


def _in_set(allowed: frozenset[int]) -> Validator:
    return lambda _servo, value: StatusError.NONE if value in allowed else StatusError.DATA_RANGE


def _in_range(low: int, high: int) -> Validator:
    return lambda _servo, value: (
        StatusError.NONE if low <= value <= high else StatusError.DATA_RANGE
    )


def _abs_within(limit_register: str) -> Validator:
    def check(servo: _TableView, value: int) -> StatusError:
        return (
            StatusError.NONE if abs(value) <= servo.get(limit_register) else StatusError.DATA_LIMIT
        )

    return check


def _goal_position(servo: _TableView, value: int) -> StatusError:
    if servo.get(Reg.OPERATING_MODE) != OperatingMode.POSITION:
        return StatusError.NONE if abs(value) <= 1_048_575 else StatusError.DATA_RANGE
    low, high = servo.get(Reg.MIN_POSITION_LIMIT), servo.get(Reg.MAX_POSITION_LIMIT)
    return StatusError.NONE if low <= value <= high else StatusError.DATA_LIMIT


def _current_limit(servo: _TableView, value: int) -> StatusError:
    top = servo.spec.default_current_limit_raw
    return StatusError.NONE if 0 <= value <= top else StatusError.DATA_RANGE


#: Value checks per register, applied to writes (registry, not an if/elif chain).
VALIDATORS: dict[str, Validator] = {
    Reg.ID: _in_range(0, MAX_SERVO_ID),
    Reg.BAUD_RATE: _in_set(frozenset(BAUD_RATE_BPS)),
    Reg.RETURN_DELAY_TIME: _in_range(0, 254),
    Reg.OPERATING_MODE: _in_set(OPERATING_MODES),
    Reg.CURRENT_LIMIT: _current_limit,
    Reg.MAX_POSITION_LIMIT: _in_range(0, 4095),
    Reg.MIN_POSITION_LIMIT: _in_range(0, 4095),
    Reg.TORQUE_ENABLE: _in_set(frozenset({0, 1})),
    Reg.LED: _in_set(frozenset({0, 1})),
    Reg.STATUS_RETURN_LEVEL: _in_set(frozenset({0, 1, 2})),
    Reg.BUS_WATCHDOG: _in_range(0, 127),
    Reg.GOAL_CURRENT: _abs_within(Reg.CURRENT_LIMIT),
    Reg.GOAL_VELOCITY: _abs_within(Reg.VELOCITY_LIMIT),
    Reg.GOAL_POSITION: _goal_position,
}

_SPAN_CACHE: dict[tuple[int, int, int], _WriteSpan | None] = {}


def _write_span(table: ControlTable, address: int, length: int) -> _WriteSpan:
    key = (table.model_number, address, length)
    span = _SPAN_CACHE.get(key)
    if span is None:
        end = address + length
        regs: list[Register] = []
        partial = False
        for reg in table.registers.values():
            reg_end = reg.address + reg.size
            if reg_end <= address or reg.address >= end:
                continue
            if reg.address < address or reg_end > end:
                partial = True
            # Aliases (Indirect ... Write/Read) share an address: keep one entry per address.
            if all(r.address != reg.address for r in regs):
                regs.append(reg)
        span = _WriteSpan(tuple(regs), partial, address < 64)
        _SPAN_CACHE[key] = span
    return span


class EmulatedServo:
    """Control table and firmware rules of one servo; physics lives in ``LeaderPhysics``.

    Args:
        servo_id: bus ID (0..252).
        model_number: as read from register 0 (1200 XL330-M288, 1020 XM430-W350, ...).
        baud_rate_value: the Baud Rate register (1 = 57600, the factory default; 6 = 4 Mbps).
        return_delay_value: Return Delay Time register (2 us LSB). Stored and readable; the
            emulator answers immediately regardless, for speed.
        firmware_version: value of Firmware Version.
    """

    def __init__(
        self,
        servo_id: int,
        model_number: int,
        *,
        baud_rate_value: int = 1,
        return_delay_value: int = 250,
        firmware_version: int = 52,
    ) -> None:
        if not 0 <= servo_id <= MAX_SERVO_ID:
            raise ValueError(f"servo id must be 0..{MAX_SERVO_ID}, got {servo_id}")
        if baud_rate_value not in BAUD_RATE_BPS:
            raise ValueError(f"baud_rate_value must be one of {sorted(BAUD_RATE_BPS)}")
        self.table: ControlTable = control_table(model_number)
        self.spec: ServoSpec = servo_spec(model_number)
        size = max(r.address + r.size for r in self.table.registers.values())
        self.memory = bytearray(size)
        # name -> (start, end, signed): `get` runs thousands of times a second.
        self._layout: dict[str, tuple[int, int, bool]] = {
            name: (reg.address, reg.address + reg.size, name in SIGNED_REGISTERS)
            for name, reg in self.table.registers.items()
        }
        self._torque_addr = self.table[Reg.TORQUE_ENABLE].address
        self._hw_error_addr = self.table[Reg.HARDWARE_ERROR_STATUS].address
        self._srl_addr = self.table[Reg.STATUS_RETURN_LEVEL].address
        self._baud_addr = self.table[Reg.BAUD_RATE].address
        self._id_addr = self.table[Reg.ID].address
        self._defaults: dict[str, int] = dict(_COMMON_DEFAULTS)
        self._defaults.update(
            {
                Reg.MODEL_NUMBER: model_number,
                Reg.FIRMWARE_VERSION: firmware_version,
                Reg.ID: servo_id,
                Reg.BAUD_RATE: baud_rate_value,
                Reg.RETURN_DELAY_TIME: return_delay_value,
                Reg.CURRENT_LIMIT: self.spec.default_current_limit_raw,
                Reg.PRESENT_INPUT_VOLTAGE: _NOMINAL_VOLTAGE_DV.get(model_number, 120),
                "Max Voltage Limit": 70 if _NOMINAL_VOLTAGE_DV.get(model_number) == 50 else 160,
                "Min Voltage Limit": 35 if _NOMINAL_VOLTAGE_DV.get(model_number) == 50 else 95,
                Reg.GOAL_PWM: 885,
            }
        )
        self.watchdog_error = False
        self._last_contact_s = 0.0
        #: A REG_WRITE waiting for ACTION: (address, data).
        self.registered_write: tuple[int, bytes] | None = None
        self.factory_reset(0xFF)

    # ----------------------------------------------------------------- raw register access
    def get(self, name: str) -> int:
        """Value of register ``name`` (signed where the register is)."""
        try:
            start, end, signed = self._layout[name]
        except KeyError:
            reg = self.table[name]  # raises the table's clear "not in the control table" error
            start, end, signed = reg.address, reg.address + reg.size, name in SIGNED_REGISTERS
        return int.from_bytes(self.memory[start:end], "little", signed=signed)

    def poke(self, name: str, value: int) -> None:
        """Set a register with no firmware checks: how the device itself updates Present *."""
        reg = self.table[name]
        value &= (1 << (8 * reg.size)) - 1
        self.memory[reg.address : reg.address + reg.size] = value.to_bytes(reg.size, "little")

    @property
    def servo_id(self) -> int:
        return self.memory[self._id_addr]

    @property
    def model_number(self) -> int:
        return self.table.model_number

    @property
    def torque_enabled(self) -> bool:
        return self.memory[self._torque_addr] == 1

    @property
    def hardware_error_status(self) -> int:
        return self.memory[self._hw_error_addr]

    @property
    def status_return_level(self) -> int:
        return self.memory[self._srl_addr]

    @property
    def baud_rate_bps(self) -> int:
        return BAUD_RATE_BPS[self.memory[self._baud_addr]]

    # ------------------------------------------------------------------ protocol-level I/O
    def read(self, address: int, length: int) -> tuple[StatusError, bytes]:
        """Bytes ``[address, address+length)``; unnamed (reserved) bytes read as stored."""
        if length <= 0:
            return StatusError.DATA_LENGTH, b""
        if address < 0 or address + length > len(self.memory):
            return StatusError.ACCESS, b""
        return StatusError.NONE, bytes(self.memory[address : address + length])

    def check_write(self, address: int, data: bytes) -> StatusError:
        """The error a write of ``data`` at ``address`` would get (NONE if it is accepted)."""
        if not data:
            return StatusError.DATA_LENGTH
        if address < 0 or address + len(data) > len(self.memory):
            return StatusError.ACCESS
        span = _write_span(self.table, address, len(data))
        if span.partial:
            return StatusError.DATA_LENGTH
        if span.eeprom and self.torque_enabled:
            return StatusError.ACCESS
        # Validate against the table as it will be after this write (a write may set
        # Current Limit and Goal Current together), so stage it on a copy.
        staged = _Staged(self, address, data)
        for reg in span.registers:
            if reg.name in READ_ONLY_REGISTERS:
                return StatusError.ACCESS
            value = staged.get(reg.name)
            if self.watchdog_error and reg.name in GOAL_REGISTERS:
                return StatusError.DATA_RANGE
            if reg.name == Reg.TORQUE_ENABLE and value == 1 and self.hardware_error_status:
                # A latched hardware error keeps torque off until REBOOT.
                return StatusError.RESULT_FAIL
            validator = VALIDATORS.get(reg.name)
            if validator is not None:
                error = validator(staged, value)
                if error:
                    return error
        return StatusError.NONE

    def write(self, address: int, data: bytes, now_s: float = 0.0) -> StatusError:
        """Apply a write if the firmware would accept it; returns the error number."""
        error = self.check_write(address, data)
        if error:
            return error
        torque_was_on = self.torque_enabled
        self.memory[address : address + len(data)] = data
        span = _write_span(self.table, address, len(data))
        for reg in span.registers:
            hook = _WRITE_HOOKS.get(reg.name)
            if hook is not None:
                hook(self, now_s, torque_was_on)
        return StatusError.NONE

    # --------------------------------------------------------------- device-level events
    def factory_reset(self, option: int = 0xFF) -> None:
        """FACTORY_RESET: 0xFF everything, 0x01 all but ID, 0x02 all but ID and baud rate."""
        keep = {0x01: (Reg.ID,), 0x02: (Reg.ID, Reg.BAUD_RATE)}.get(option, ())
        kept = {name: self.get(name) for name in keep}
        self.memory[:] = bytes(len(self.memory))
        for name, value in self._defaults.items():
            if name in self.table:
                self.poke(name, value)
        for name, value in kept.items():
            self.poke(name, value)
        self.watchdog_error = False
        self.registered_write = None

    def reboot(self) -> None:
        """REBOOT: RAM (address >= 64) back to defaults, EEPROM kept, errors cleared."""
        eeprom = bytes(self.memory[:64])
        present = {
            name: self.get(name)
            for name in (Reg.PRESENT_POSITION, Reg.PRESENT_VELOCITY)
            if name in self.table
        }
        self.factory_reset(0xFF)
        self.memory[:64] = eeprom
        for name, value in present.items():
            self.poke(name, value)
        self.poke(Reg.GOAL_POSITION, present.get(Reg.PRESENT_POSITION, 0))

    def raise_hardware_error(self, bits: int, *, force_torque_off: bool = False) -> None:
        """Latch Hardware Error Status bits; torque goes off if Shutdown selects them."""
        self.poke(Reg.HARDWARE_ERROR_STATUS, self.hardware_error_status | bits)
        if force_torque_off or bits & self.get(Reg.SHUTDOWN):
            self.poke(Reg.TORQUE_ENABLE, 0)

    def contact(self, now_s: float) -> None:
        """A packet addressed to this servo arrived: feed the Bus Watchdog."""
        self._last_contact_s = now_s

    def update_watchdog(self, now_s: float) -> None:
        """Trip the Bus Watchdog if the host has been silent for longer than its period."""
        if self.watchdog_error:
            return
        period = self.memory[self._layout[Reg.BUS_WATCHDOG][0]]
        if 0 < period <= 127 and now_s - self._last_contact_s > period * BUS_WATCHDOG_UNIT_S:
            self.watchdog_error = True
            self.poke(Reg.BUS_WATCHDOG, -1)
            # The servo stops: hold where it is, drive no current.
            self.poke(Reg.GOAL_POSITION, self.get(Reg.PRESENT_POSITION))

    def __repr__(self) -> str:
        return f"EmulatedServo(id={self.servo_id}, model={self.table.model_name})"


class _Staged:
    """Read-through view of a servo's table with one pending write applied."""

    __slots__ = ("_memory", "_servo", "spec")

    def __init__(self, servo: EmulatedServo, address: int, data: bytes) -> None:
        self._servo = servo
        self.spec = servo.spec
        memory = bytearray(servo.memory)
        memory[address : address + len(data)] = data
        self._memory = memory

    def get(self, name: str) -> int:
        reg = self._servo.table[name]
        raw = self._memory[reg.address : reg.address + reg.size]
        return int.from_bytes(raw, "little", signed=name in SIGNED_REGISTERS)


def _on_torque_enable(servo: EmulatedServo, _now_s: float, torque_was_on: bool) -> None:
    # X-series firmware copies Present Position into Goal Position when torque turns on,
    # so a position-mode servo never jumps to a stale goal.
    if servo.torque_enabled and not torque_was_on:
        servo.poke(Reg.GOAL_POSITION, servo.get(Reg.PRESENT_POSITION))


def _on_bus_watchdog(servo: EmulatedServo, now_s: float, _torque_was_on: bool) -> None:
    # Writing 0 clears a latched watchdog error; any write restarts the period.
    if servo.get(Reg.BUS_WATCHDOG) == 0:
        servo.watchdog_error = False
    servo.contact(now_s)


_WRITE_HOOKS: dict[str, Callable[[EmulatedServo, float, bool], None]] = {
    Reg.TORQUE_ENABLE: _on_torque_enable,
    Reg.BUS_WATCHDOG: _on_bus_watchdog,
}
