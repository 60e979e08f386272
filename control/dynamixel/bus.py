"""A Dynamixel Protocol 2.0 bus on top of the official ROBOTIS SDK.

Everything on the wire is built by ``dynamixel_sdk`` (``PacketHandler``,
``GroupSyncRead``, ``GroupSyncWrite``); this module adds what a control loop needs on
top: register lookup by name from each servo's own control table, signed decoding,
bounded retries with readable counters, and typed errors that name the servo.

The port can be a real ``dynamixel_sdk.PortHandler`` (USB adapter or the virtual
GELLO's pty) or any object with the same methods (the virtual GELLO's in-process port),
so identical driver code runs on hardware and in a deterministic simulation.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import numpy as np
from dynamixel_sdk import (
    BROADCAST_ID,
    COMM_SUCCESS,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from gelloforce.control.dynamixel.constants import ALERT_BIT, GELLO_BAUD_BPS
from gelloforce.control.dynamixel.control_table import (
    SIGNED_REGISTERS,
    ControlTable,
    Reg,
    control_table,
)
from gelloforce.control.dynamixel.errors import (
    CommunicationError,
    DynamixelError,
    HardwareAlertError,
    ServoStatusError,
    communication_error,
)

PROTOCOL_VERSION = 2.0
T = TypeVar("T")

#: How long one ``readPort`` call may block waiting for reply bytes. The SDK opens
#: pyserial with ``timeout=0``, so its receive loop busy-polls ``select(..., 0)`` for the
#: whole reply time. On a small machine that spinning competes with whatever has to run
#: for the reply to arrive at all: the kernel's tty worker that moves bytes across a pty
#: (and a USB adapter's driver), and the virtual GELLO itself. Measured on the 2-core CI
#: machine with ``benchmarks/loop_rate.py``: at 500 Hz over the pty the busy-polling read
#: missed about 1% of ticks (stalls of 2-5 ms), a blocking read of at most 1 ms missed
#: 1 in 5000, and 1 kHz became sustainable. The SDK's own packet timeout still decides
#: when a servo counts as silent; this only bounds each wait inside it, so a silent servo
#: is reported no later than before.
READ_BLOCK_S = 0.001


class BusPort(Protocol):
    """What the bus itself calls on its port: a ``dynamixel_sdk.PortHandler`` or an object
    with the same interface (the SDK's ``PacketHandler`` and groups use the rest of it)."""

    def clearPort(self) -> None: ...
    def closePort(self) -> None: ...


def to_signed(value: int, size: int) -> int:
    bits = 8 * size
    return value - (1 << bits) if value & (1 << (bits - 1)) else value


def to_unsigned(value: int, size: int) -> int:
    bits = 8 * size
    if not -(1 << (bits - 1)) <= value < (1 << bits):
        raise ValueError(f"{value} does not fit in {size} byte(s)")
    return value & ((1 << bits) - 1)


@dataclass
class BusStats:
    """Counters a person can read to judge the health of the bus."""

    transactions: int = 0
    retries: int = 0
    #: Final failures (after retries), by error class name.
    failures: Counter[str] = field(default_factory=Counter)
    #: Retries and failures per servo ID.
    retries_by_id: Counter[int] = field(default_factory=Counter)
    failures_by_id: Counter[int] = field(default_factory=Counter)

    def as_dict(self) -> dict[str, object]:
        return {
            "transactions": self.transactions,
            "retries": self.retries,
            "failures": dict(self.failures),
            "retries_by_id": dict(self.retries_by_id),
            "failures_by_id": dict(self.failures_by_id),
        }

    @property
    def errors(self) -> int:
        return sum(self.failures.values())


@dataclass(frozen=True, slots=True)
class BlockState:
    """Raw Present Current/Velocity/Position of several servos from one sync read."""

    ids: tuple[int, ...]
    current_raw: np.ndarray  # (n,) int
    velocity_raw: np.ndarray  # (n,) int
    position_raw: np.ndarray  # (n,) int


class DynamixelBus:
    """Servos on one serial port, addressed by ID, registers looked up by name.

    Args:
        port: an opened ``PortHandler`` or an object with the same interface.
        retries: extra attempts for a failed transaction before raising; transient noise
            on a long daisy chain is normal, a servo that stays silent is not.
    """

    def __init__(self, port: BusPort, retries: int = 2, fast_sync_read: bool = True) -> None:
        if retries < 0:
            raise ValueError("retries must be >= 0")
        #: Use FAST SYNC READ (X-series firmware >= 45) and fall back to SYNC_READ.
        self.fast_sync_read = fast_sync_read
        self._fast_sync_supported: bool | None = None
        self.port = port
        self.packet = PacketHandler(PROTOCOL_VERSION)
        self.retries = retries
        self.stats = BusStats()
        self.tables: dict[int, ControlTable] = {}
        # The SDK's port is not thread-safe; the doctor and the loop may share a bus.
        self._lock = threading.RLock()
        self._sync_reads: dict[tuple[tuple[int, ...], int, int], GroupSyncRead] = {}
        self._sync_writes: dict[tuple[str, tuple[int, ...]], tuple[GroupSyncWrite, int]] = {}
        self._state_dtypes: dict[int, tuple[ControlTable, np.dtype]] = {}

    # -- opening -------------------------------------------------------------------
    @classmethod
    def open(
        cls,
        device: str,
        baud_rate: int = GELLO_BAUD_BPS,
        retries: int = 2,
        read_block_s: float = READ_BLOCK_S,
    ) -> DynamixelBus:
        """Open a serial device (USB adapter or pty) at ``baud_rate``.

        ``read_block_s`` bounds each blocking wait for reply bytes (see ``READ_BLOCK_S``);
        0 restores the SDK's busy-polling read.
        """
        if read_block_s < 0:
            raise ValueError("read_block_s must be >= 0")
        port = PortHandler(device)
        try:
            opened = port.openPort()
        except Exception as exc:  # pyserial raises SerialException with errno text
            raise DynamixelError(None, f"open {device}", str(exc)) from exc
        if not opened:
            raise DynamixelError(None, f"open {device}", "the port could not be opened")
        if not port.setBaudRate(baud_rate):
            port.closePort()
            raise DynamixelError(None, f"open {device}", f"baud rate {baud_rate} refused")
        # setBaudRate re-creates the pyserial object with timeout=0: set ours afterwards.
        port.ser.timeout = read_block_s
        return cls(port, retries=retries)

    def close(self) -> None:
        with self._lock:
            self.port.closePort()

    def __enter__(self) -> DynamixelBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- transactions with retry ---------------------------------------------------
    def _retrying(self, operation: str, servo_id: int | None, attempt_fn: Callable[[int], T]) -> T:
        """``attempt_fn(attempt_number)`` until it returns, with bounded retries.

        The one retry policy of the bus (call it holding ``_lock``): a communication
        error (timeout, corrupt packet) is retried after clearing the port; a servo that
        answered and refused (a status error, a hardware alert) is not, since asking again
        cannot help. Whatever is finally raised is counted once, in :meth:`_count`.
        """
        last: CommunicationError | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
                if servo_id is not None:
                    self.stats.retries_by_id[servo_id] += 1
                self.port.clearPort()
            try:
                return attempt_fn(attempt + 1)
            except CommunicationError as exc:
                last = exc
            except DynamixelError as exc:
                raise self._count(exc) from None
        if last is None:  # retries < 0 would skip every attempt
            raise RuntimeError(f"{operation}: no attempt was made")
        raise self._count(last)

    def _check_reply(
        self, servo_id: int | None, operation: str, result: int, error: int, attempt: int
    ) -> None:
        """Raise what a reply's communication result and status error byte say."""
        if result != COMM_SUCCESS:
            raise communication_error(servo_id, operation, result, attempt)
        if error & ~ALERT_BIT:
            raise ServoStatusError(servo_id or 0, operation, error)
        if error & ALERT_BIT and servo_id is not None:
            raise self._alert(servo_id)

    def _run(
        self,
        servo_id: int | None,
        operation: str,
        attempt_fn: Callable[[], tuple[T, int, int]],
    ) -> T:
        """Run ``attempt_fn() -> (value, comm_result, error)`` with bounded retries."""

        def attempt(number: int) -> T:
            value, result, error = attempt_fn()
            self._check_reply(servo_id, operation, result, error, number)
            return value

        with self._lock:
            self.stats.transactions += 1
            return self._retrying(operation, servo_id, attempt)

    def _count(self, error: DynamixelError) -> DynamixelError:
        """Count a failure the caller is about to raise (by kind and by servo)."""
        self.stats.failures[type(error).__name__] += 1
        if error.servo_id is not None:
            self.stats.failures_by_id[error.servo_id] += 1
        return error

    def _alert(self, servo_id: int) -> HardwareAlertError:
        table = self.tables.get(servo_id) or control_table(self._ping_raw(servo_id))
        reg = table[Reg.HARDWARE_ERROR_STATUS]
        status, result, _ = self.packet.read1ByteTxRx(self.port, servo_id, reg.address)
        return HardwareAlertError(servo_id, status if result == COMM_SUCCESS else 0)

    def _ping_raw(self, servo_id: int) -> int:
        model, result, error = self.packet.ping(self.port, servo_id)
        if result != COMM_SUCCESS:
            raise communication_error(servo_id, "ping", result, 1)
        return model

    # -- discovery -------------------------------------------------------------------
    def ping(self, servo_id: int) -> int:
        """Model number of ``servo_id``; also loads its control table for later calls."""

        def attempt() -> tuple[int, int, int]:
            model, result, error = self.packet.ping(self.port, servo_id)
            # A ping with the Alert bit still proves presence; don't let it fail discovery.
            return model, result, error & ~ALERT_BIT

        model = self._run(servo_id, "ping", attempt)
        self.tables[servo_id] = control_table(model)
        return model

    def scan(self, ids: Iterable[int]) -> dict[int, int]:
        """Ping each ID; returns {id: model number} of those that answered."""
        found = {}
        for servo_id in ids:
            try:
                found[servo_id] = self.ping(servo_id)
            except CommunicationError:
                continue
        return found

    def table(self, servo_id: int) -> ControlTable:
        if servo_id not in self.tables:
            self.ping(servo_id)
        return self.tables[servo_id]

    # -- single registers ------------------------------------------------------------
    def read(self, servo_id: int, name: str) -> int:
        reg = self.table(servo_id)[name]
        fn = {
            1: self.packet.read1ByteTxRx,
            2: self.packet.read2ByteTxRx,
            4: self.packet.read4ByteTxRx,
        }[reg.size]
        raw = self._run(servo_id, f"read {name}", lambda: fn(self.port, servo_id, reg.address))
        return to_signed(raw, reg.size) if name in SIGNED_REGISTERS else raw

    def write(self, servo_id: int, name: str, value: int) -> None:
        reg = self.table(servo_id)[name]
        raw = to_unsigned(int(value), reg.size)
        fn = {
            1: self.packet.write1ByteTxRx,
            2: self.packet.write2ByteTxRx,
            4: self.packet.write4ByteTxRx,
        }[reg.size]

        def attempt() -> tuple[None, int, int]:
            result, error = fn(self.port, servo_id, reg.address, raw)
            return None, result, error

        self._run(servo_id, f"write {name}={value}", attempt)

    def reboot(self, servo_id: int) -> None:
        """Reboot a servo (clears Hardware Error Status; RAM returns to defaults)."""

        def attempt() -> tuple[None, int, int]:
            result, error = self.packet.reboot(self.port, servo_id)
            return None, result, error & ~ALERT_BIT

        self._run(servo_id, "reboot", attempt)

    # -- group operations ------------------------------------------------------------
    def _common_register(self, ids: Iterable[int], name: str) -> tuple[int, int]:
        regs = {(self.table(i)[name].address, self.table(i)[name].size) for i in ids}
        if len(regs) != 1:
            raise DynamixelError(None, f"sync {name}", f"servos disagree on its address: {regs}")
        return regs.pop()

    def sync_read_block(self, ids: tuple[int, ...], first: str, last: str) -> dict[int, bytes]:
        """One SYNC_READ of the contiguous block ``first..last`` from every servo in ``ids``.

        Uses ``GroupSyncRead`` to send the instruction and the SDK's ``readRx`` for each
        reply, so that each servo's status error byte is seen (``GroupSyncRead.rxPacket``
        drops it) and a silent servo is named.
        """
        blocks = {self.table(i).block(first, last) for i in ids}
        if len(blocks) != 1:
            raise DynamixelError(None, f"sync read {first}..{last}", f"layouts differ: {blocks}")
        start, length = blocks.pop()
        key = (ids, start, length)
        group = self._sync_reads.get(key)
        if group is None:
            group = GroupSyncRead(self.port, self.packet, start, length)
            for servo_id in ids:
                group.addParam(servo_id)
            self._sync_reads[key] = group
        operation = f"sync read {first}..{last}"

        def attempt(number: int) -> dict[int, bytes]:
            result = group.txPacket()
            if result != COMM_SUCCESS:
                raise communication_error(None, operation, result, number)
            out: dict[int, bytes] = {}
            for servo_id in ids:
                data, result, error = self.packet.readRx(self.port, servo_id, length)
                if result != COMM_SUCCESS:
                    self.stats.retries_by_id[servo_id] += 1  # the servo that went silent
                self._check_reply(servo_id, operation, result, error, number)
                out[servo_id] = bytes(data)
            return out

        with self._lock:
            self.stats.transactions += 1
            if self.fast_sync_read and self._fast_sync_supported is not False:
                try:
                    fast = self._fast_sync_read(group, ids, length, operation)
                except DynamixelError as exc:
                    raise self._count(exc) from None
                if fast is not None:
                    return fast
                self.stats.retries += 1  # fall through to the slow path, which names culprits
            out = self._retrying(operation, None, attempt)
            if self._fast_sync_supported is None and self.fast_sync_read:
                # Fast Sync Read has never worked on this bus but the plain one does:
                # old firmware. Stop trying it.
                self._fast_sync_supported = False
            return out

    def _fast_sync_read(
        self, group: GroupSyncRead, ids: tuple[int, ...], length: int, operation: str
    ) -> dict[int, bytes] | None:
        """FAST SYNC READ (0x8A): every servo's block in one status packet.

        One packet instead of eight halves the SDK's per-tick work and the wire time. Its
        frame is [ERR ID DATA CRC] per servo, in the order requested; the error bytes are
        checked exactly as the plain path checks them. Any communication failure returns
        None: the caller retries with the plain SYNC_READ, whose per-servo replies name
        the servo that failed.
        """
        if group.fastSyncReadTxPacket() != COMM_SUCCESS:
            return None
        segment = length + 4
        raw, result, _ = self.packet.fastSyncReadRx(self.port, BROADCAST_ID, segment * len(ids))
        if result != COMM_SUCCESS or len(raw) < segment * len(ids):
            return None
        out: dict[int, bytes] = {}
        for k, servo_id in enumerate(ids):
            base = k * segment
            error, got_id = raw[base], raw[base + 1]
            if got_id != servo_id:
                return None
            self._check_reply(servo_id, operation, COMM_SUCCESS, error, 1)
            out[servo_id] = bytes(raw[base + 2 : base + 2 + length])
        self._fast_sync_supported = True
        return out

    def read_state(self, ids: tuple[int, ...]) -> BlockState:
        """Present Current, Velocity and Position of ``ids`` in one sync read (126..135)."""
        data = self.sync_read_block(ids, Reg.PRESENT_CURRENT, Reg.PRESENT_POSITION)
        dtype = self._state_dtype(ids[0])
        # One structured view over the concatenated replies decodes all servos at once.
        rows = np.frombuffer(b"".join(data[i] for i in ids), dtype=dtype)
        return BlockState(
            ids=ids,
            current_raw=rows["current"].astype(np.int64),
            velocity_raw=rows["velocity"].astype(np.int64),
            position_raw=rows["position"].astype(np.int64),
        )

    def _state_dtype(self, servo_id: int) -> np.dtype:
        """Little-endian signed layout of the Present Current..Position block, from the table
        (built once per control table: every tick's read asks for it)."""
        table = self.table(servo_id)
        cached = self._state_dtypes.get(id(table))
        if cached is not None and cached[0] is table:
            return cached[1]
        dtype = self._build_state_dtype(table)
        self._state_dtypes[id(table)] = (table, dtype)
        return dtype

    @staticmethod
    def _build_state_dtype(table: ControlTable) -> np.dtype:
        start = table[Reg.PRESENT_CURRENT].address
        fields = {
            "current": Reg.PRESENT_CURRENT,
            "velocity": Reg.PRESENT_VELOCITY,
            "position": Reg.PRESENT_POSITION,
        }
        _, length = table.block(Reg.PRESENT_CURRENT, Reg.PRESENT_POSITION)
        return np.dtype(
            {
                "names": list(fields),
                "formats": [f"<i{table[reg].size}" for reg in fields.values()],
                "offsets": [table[reg].address - start for reg in fields.values()],
                "itemsize": length,
            }
        )

    def sync_write(self, name: str, values: Mapping[int, int]) -> None:
        """One SYNC_WRITE of ``name`` to every servo in ``values`` (no replies expected)."""
        key = (name, tuple(values))
        cached = self._sync_writes.get(key)
        if cached is None:
            address, size = self._common_register(values.keys(), name)
            group = GroupSyncWrite(self.port, self.packet, address, size)
            for servo_id in values:
                group.addParam(servo_id, [0] * size)
            cached = self._sync_writes[key] = (group, size)
        group, size = cached
        # Reuse the group (changeParam) instead of rebuilding it: this runs every tick.
        for servo_id, value in values.items():
            raw = to_unsigned(int(value), size)
            group.changeParam(servo_id, list(raw.to_bytes(size, "little")))

        def attempt() -> tuple[None, int, int]:
            return None, group.txPacket(), 0

        self._run(None, f"sync write {name}", attempt)

    # -- conveniences ----------------------------------------------------------------
    def set_torque(self, ids: Iterable[int], enabled: bool) -> None:
        for servo_id in ids:
            self.write(servo_id, Reg.TORQUE_ENABLE, int(enabled))

    def set_operating_mode(self, ids: Iterable[int], mode: int) -> None:
        """Change Operating Mode (EEPROM) safely: torque off first, as the servo demands."""
        for servo_id in ids:
            if self.read(servo_id, Reg.OPERATING_MODE) == mode:
                continue
            self.write(servo_id, Reg.TORQUE_ENABLE, 0)
            self.write(servo_id, Reg.OPERATING_MODE, mode)

    def set_bus_watchdog(self, ids: Iterable[int], timeout_ms: int) -> None:
        """Arm the Bus Watchdog (98): a servo stops by itself if the host goes silent.

        The register counts in 20 ms units (1..127); 0 disables it. Writing 0 first also
        clears a tripped watchdog (which reads back -1) so the servo accepts goals again.
        """
        units = 0 if timeout_ms <= 0 else min(127, max(1, round(timeout_ms / 20)))
        for servo_id in ids:
            self.write(servo_id, Reg.BUS_WATCHDOG, 0)
            if units:
                self.write(servo_id, Reg.BUS_WATCHDOG, units)
