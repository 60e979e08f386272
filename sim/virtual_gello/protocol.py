"""Protocol 2.0 as a bus of X-series servos speaks it: one handler per instruction.

:class:`ServoBus` frames and routes instruction packets to the servos they address (by
ID, Baud Rate and injected faults), runs the instruction on each, and builds the status
packets the bus carries back, honouring Status Return Level, the Alert bit and the
firmware's quirks (a write that changes the ID is answered under the old ID; a
broadcast FACTORY_RESET is ignored; FAST SYNC READ's chained CRC). What a servo does
with a register is the emulated servo's business (``sim/emulated_servo.py``); what the
arm does with the goals is the physics' (``registers.py``): :class:`ServoBus` only
tells its owner when a table may have changed (:meth:`_tables_written`) and when
servos were reset (:meth:`_servos_reset`).
"""

from __future__ import annotations

import random
import struct
import threading
from collections.abc import Callable, Iterator

from gelloforce.control.dynamixel.constants import ALERT_BIT, StatusError
from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.sim.dxl_protocol import (
    BROADCAST_ID,
    Instruction,
    Packet,
    PacketParser,
    crc16,
    encode_status,
)
from gelloforce.sim.emulated_servo import EmulatedServo
from gelloforce.sim.virtual_gello.faults import ServoFaults

READ_INSTRUCTIONS = frozenset(
    {
        Instruction.READ,
        Instruction.SYNC_READ,
        Instruction.FAST_SYNC_READ,
        Instruction.BULK_READ,
        Instruction.FAST_BULK_READ,
    }
)


def _written_range(packet: Packet) -> tuple[int | None, int]:
    """(address, length) a WRITE or SYNC_WRITE writes; (None, 0): possibly anything."""
    params = packet.params
    if packet.instruction == Instruction.WRITE and len(params) > 2:
        return int.from_bytes(params[:2], "little"), len(params) - 2
    if packet.instruction == Instruction.SYNC_WRITE and len(params) >= 4:
        address, length = struct.unpack_from("<HH", params)
        return address, length
    return None, 0


class ServoBus:
    """A chain of emulated servos behind one Protocol 2.0 bus."""

    def __init__(self, servos: list[EmulatedServo], seed: int) -> None:
        self.servos = servos
        self.time_s = 0.0
        self._rng = random.Random(seed)
        self._faults = [ServoFaults() for _ in servos]
        self._fault_of = {id(s): f for s, f in zip(servos, self._faults, strict=True)}
        self._parser = PacketParser()
        self._link_baud: int | None = None
        #: Guards all state; transports hold it while handling a packet or stepping.
        self.lock = threading.RLock()
        self._by_id: dict[int, int] = {}
        self._refresh_ids()
        self._handlers: dict[int, Callable[[Packet], list[bytes]]] = {
            Instruction.PING: self._ping,
            Instruction.READ: self._read,
            Instruction.WRITE: self._write,
            Instruction.REG_WRITE: self._reg_write,
            Instruction.ACTION: self._action,
            Instruction.FACTORY_RESET: self._factory_reset,
            Instruction.REBOOT: self._reboot,
            Instruction.SYNC_READ: self._sync_read,
            Instruction.FAST_SYNC_READ: self._fast_sync_read,
            Instruction.SYNC_WRITE: self._sync_write,
            Instruction.BULK_READ: self._bulk_read,
            Instruction.BULK_WRITE: self._bulk_write,
        }

    # -- what the owner is told
    def _tables_written(self, address: int | None = None, length: int = 0) -> None:
        """A packet that may change a control table arrived (before it runs).

        ``address``/``length``: the one range a WRITE or SYNC_WRITE writes (on every
        servo it addresses); None for the instructions that may change anything.
        """

    def _servos_reset(self) -> None:
        """Servos were factory-reset or rebooted (their Present * registers are stale)."""

    def handle(self, data: bytes, baud_rate_bps: int | None = None) -> bytes:
        """Feed raw bytes (one or more instruction packets, possibly partial); return replies.

        ``baud_rate_bps`` is the host's line speed: only servos set to that Baud Rate hear
        the packet, as on a real bus. ``None`` means every servo hears it.
        """
        with self.lock:
            return b"".join(self.handle_packet(p, baud_rate_bps) for p in self._parser.feed(data))

    def handle_packet(self, packet: Packet, baud_rate_bps: int | None = None) -> bytes:
        """Process one framed instruction packet; the bytes the bus would carry back."""
        with self.lock:
            self._link_baud = baud_rate_bps
            if packet.instruction == Instruction.STATUS:
                return b""  # another device's reply (or our own echo): not for us
            if not packet.crc_ok:
                return self._crc_error(packet)
            for servo in self._addressed(packet.servo_id):
                servo.contact(self.time_s)
            handler = self._handlers.get(packet.instruction)
            if (
                packet.instruction not in READ_INSTRUCTIONS
                and packet.instruction != Instruction.PING
            ):
                # The host may change a control table.
                self._tables_written(*_written_range(packet))
            if handler is None:
                if packet.servo_id == BROADCAST_ID:
                    return b""
                return b"".join(
                    self._reply(s, packet.instruction, StatusError.INSTRUCTION)
                    for s in self._addressed(packet.servo_id)
                )
            return b"".join(handler(packet))

    def _addressed(self, servo_id: int) -> list[EmulatedServo]:
        """Servos that hear a packet for ``servo_id``: present, not silenced, same baud rate."""
        baud = self._link_baud
        if servo_id == BROADCAST_ID:
            return [
                s
                for s, f in zip(self.servos, self._faults, strict=True)
                if not f.silenced and (baud is None or s.baud_rate_bps == baud)
            ]
        index = self._by_id.get(servo_id)
        if index is None or self._faults[index].silenced:
            return []
        servo = self.servos[index]
        return [servo] if baud is None or servo.baud_rate_bps == baud else []

    def _refresh_ids(self) -> None:
        self._by_id = {}
        for index, servo in enumerate(self.servos):
            # Two servos with one ID both answer on a real bus (garbled); the first wins here.
            self._by_id.setdefault(servo.servo_id, index)

    def _status_error(self, servo: EmulatedServo, error: int) -> int:
        return error | (ALERT_BIT if servo.hardware_error_status else 0)

    def _reply(
        self,
        servo: EmulatedServo,
        instruction: int,
        error: int,
        params: bytes = b"",
        as_of: tuple[int, int] | None = None,
    ) -> bytes:
        """A status packet from ``servo``, subject to Status Return Level and injected faults.

        ``as_of`` is (ID, Status Return Level) when the packet arrived: a write that changes
        either is still answered under the old values, as the firmware does.
        """
        servo_id, level = (
            as_of if as_of is not None else (servo.servo_id, servo.status_return_level)
        )
        if instruction != Instruction.PING and (
            level == 0 or (level == 1 and instruction not in READ_INSTRUCTIONS)
        ):
            return b""
        packet = encode_status(servo_id, self._status_error(servo, error), params)
        return self._apply_faults(servo, packet)

    def _apply_faults(self, servo: EmulatedServo, packet: bytes) -> bytes:
        return self._fault_of[id(servo)].apply(packet, self._rng)

    def _crc_error(self, packet: Packet) -> bytes:
        # A servo whose ID matches answers a bad-CRC instruction with CRC Error (0x03);
        # broadcast packets with a bad CRC get no answer (they never do, except PING).
        if packet.servo_id == BROADCAST_ID:
            return b""
        return b"".join(
            self._reply(s, packet.instruction, StatusError.CRC)
            for s in self._addressed(packet.servo_id)
        )

    # -- instruction handlers: each returns the replies in bus order
    def _ping(self, packet: Packet) -> list[bytes]:
        servos = self._addressed(packet.servo_id)
        if packet.servo_id == BROADCAST_ID:
            servos = sorted(servos, key=lambda s: s.servo_id)
        replies = []
        for servo in servos:
            model = servo.model_number
            params = bytes((model & 0xFF, model >> 8, servo.get(Reg.FIRMWARE_VERSION)))
            replies.append(self._reply(servo, Instruction.PING, StatusError.NONE, params))
        return replies

    def _read_reply(
        self, servo: EmulatedServo, instruction: int, address: int, length: int
    ) -> bytes:
        error, data = servo.read(address, length)
        if error:
            # Pad with zeros: the SDK indexes the data it asked for even on an error reply.
            data = bytes(max(0, min(length, 1024)))
        return self._reply(servo, instruction, error, data)

    def _read(self, packet: Packet) -> list[bytes]:
        if packet.servo_id == BROADCAST_ID:
            return []
        servos = self._addressed(packet.servo_id)
        if len(packet.params) != 4:
            return [self._reply(s, packet.instruction, StatusError.INSTRUCTION) for s in servos]
        address, length = struct.unpack_from("<HH", packet.params)
        return [self._read_reply(s, packet.instruction, address, length) for s in servos]

    def _write_request(
        self, packet: Packet
    ) -> tuple[list[EmulatedServo], int, bytes] | list[bytes]:
        """(servos, address, data) of a WRITE or REG_WRITE, or the replies refusing it."""
        servos = self._addressed(packet.servo_id)
        if len(packet.params) < 3:
            if packet.servo_id == BROADCAST_ID:
                return []
            return [self._reply(s, packet.instruction, StatusError.INSTRUCTION) for s in servos]
        address = packet.params[0] | (packet.params[1] << 8)
        return servos, address, packet.params[2:]

    def _write(self, packet: Packet) -> list[bytes]:
        request = self._write_request(packet)
        if isinstance(request, list):
            return request
        servos, address, data = request
        replies = []
        for servo in servos:
            as_of = (servo.servo_id, servo.status_return_level)
            error = servo.write(address, data, self.time_s)
            if packet.servo_id != BROADCAST_ID:
                replies.append(self._reply(servo, packet.instruction, error, as_of=as_of))
        if address < 64:
            self._refresh_ids()
        return replies

    def _reg_write(self, packet: Packet) -> list[bytes]:
        request = self._write_request(packet)
        if isinstance(request, list):
            return request
        servos, address, data = request
        replies = []
        for servo in servos:
            error = servo.check_write(address, data)
            if not error:
                servo.registered_write = (address, data)
                servo.poke("Registered Instruction", 1)
            if packet.servo_id != BROADCAST_ID:
                replies.append(self._reply(servo, packet.instruction, error))
        return replies

    def _action(self, packet: Packet) -> list[bytes]:
        replies = []
        for servo in self._addressed(packet.servo_id):
            pending = servo.registered_write
            error = StatusError.INSTRUCTION if pending is None else StatusError.NONE
            if pending is not None:
                servo.registered_write = None
                servo.poke("Registered Instruction", 0)
                error = servo.write(pending[0], pending[1], self.time_s)
            if packet.servo_id != BROADCAST_ID:
                replies.append(self._reply(servo, packet.instruction, error))
        self._refresh_ids()
        return replies

    def _factory_reset(self, packet: Packet) -> list[bytes]:
        if packet.servo_id == BROADCAST_ID:
            return []  # the firmware ignores a broadcast factory reset
        replies = []
        for servo in self._addressed(packet.servo_id):
            if servo.torque_enabled:
                replies.append(self._reply(servo, packet.instruction, StatusError.ACCESS))
                continue
            replies.append(self._reply(servo, packet.instruction, StatusError.NONE))
            servo.factory_reset(packet.params[0] if packet.params else 0xFF)
        self._refresh_ids()
        self._servos_reset()
        return replies

    def _reboot(self, packet: Packet) -> list[bytes]:
        replies = []
        for servo in self._addressed(packet.servo_id):
            # The status goes out before the restart, so it still carries the Alert bit.
            if packet.servo_id != BROADCAST_ID:
                replies.append(self._reply(servo, packet.instruction, StatusError.NONE))
            servo.reboot()
            servo.contact(self.time_s)
        self._servos_reset()
        return replies

    def _sync_targets(self, packet: Packet) -> tuple[int, int, bytes] | None:
        if packet.servo_id != BROADCAST_ID or len(packet.params) < 4:
            return None
        address, length = struct.unpack_from("<HH", packet.params)
        return address, length, packet.params[4:]

    def _sync_read(self, packet: Packet) -> list[bytes]:
        parsed = self._sync_targets(packet)
        if parsed is None:
            return []
        address, length, ids = parsed
        replies = []
        for servo_id in ids:
            for servo in self._addressed(servo_id):
                replies.append(self._read_reply(servo, packet.instruction, address, length))
        return replies

    def _fast_sync_read(self, packet: Packet) -> list[bytes]:
        """One status packet from ID 0xFE with [ERR ID DATA CRC] per servo (e-manual layout).

        Each servo appends its segment to the packet the previous one started; a segment's
        two CRC bytes are the running CRC of the whole packet so far, so the last segment's
        CRC is the packet CRC the host checks. A dropped or silent servo leaves a gap that
        makes the packet short, which the host reports as a timeout or corrupt packet.
        """
        parsed = self._sync_targets(packet)
        if parsed is None:
            return []
        address, length, ids = parsed
        servos = [s for sid in ids for s in self._addressed(sid)]
        if not servos:
            return []
        total_len = 1 + len(servos) * (length + 4)  # INST + segments (last CRC included)
        head = bytes(
            (
                0xFF,
                0xFF,
                0xFD,
                0x00,
                BROADCAST_ID,
                total_len & 0xFF,
                total_len >> 8,
                Instruction.STATUS,
            )
        )
        out = bytearray(head)
        crc = crc16(head)
        for servo in servos:
            error, data = servo.read(address, length)
            if error:
                data = bytes(length)
            segment = bytes((self._status_error(servo, error), servo.servo_id)) + data
            crc = crc16(segment, crc)
            crc_bytes = bytes((crc & 0xFF, crc >> 8))
            crc = crc16(crc_bytes, crc)  # the next segment's CRC runs over these bytes too
            out += self._apply_faults(servo, segment + crc_bytes)
        return [bytes(out)]

    def _sync_write(self, packet: Packet) -> list[bytes]:
        parsed = self._sync_targets(packet)
        if parsed is None or parsed[1] == 0:
            return []
        address, length, body = parsed
        for start in range(0, len(body) - length, length + 1):
            for servo in self._addressed(body[start]):
                servo.write(address, body[start + 1 : start + 1 + length], self.time_s)
        if address < 64:
            self._refresh_ids()
        return []

    @staticmethod
    def _bulk_read_entries(params: bytes) -> Iterator[tuple[int, int, int]]:
        """(ID, address, length) blocks of a BULK_READ; a truncated tail is ignored."""
        for pos in range(0, len(params) - 4, 5):
            address, length = struct.unpack_from("<HH", params, pos + 1)
            yield params[pos], address, length

    @staticmethod
    def _bulk_write_entries(params: bytes) -> Iterator[tuple[int, int, bytes]]:
        """(ID, address, data) blocks of a BULK_WRITE; a truncated tail is ignored."""
        pos = 0
        while pos + 5 <= len(params):
            address, length = struct.unpack_from("<HH", params, pos + 1)
            servo_id, pos = params[pos], pos + 5
            if pos + length > len(params):
                return
            yield servo_id, address, params[pos : pos + length]
            pos += length

    def _bulk_read(self, packet: Packet) -> list[bytes]:
        if packet.servo_id != BROADCAST_ID:
            return []
        replies = []
        for servo_id, address, length in self._bulk_read_entries(packet.params):
            for servo in self._addressed(servo_id):
                replies.append(self._read_reply(servo, packet.instruction, address, length))
        return replies

    def _bulk_write(self, packet: Packet) -> list[bytes]:
        if packet.servo_id != BROADCAST_ID:
            return []
        for servo_id, address, data in self._bulk_write_entries(packet.params):
            for servo in self._addressed(servo_id):
                servo.write(address, data, self.time_s)
        self._refresh_ids()
        return []
