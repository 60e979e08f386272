"""Dynamixel Protocol 2.0 packet codec for the device side: CRC, byte stuffing, stream parser.

The client side of gelloforce never hand-encodes packets (it uses the official SDK); this
module exists so the virtual GELLO can answer that SDK byte for byte. Everything here is
table-driven or done with ``bytes.find``/``bytes.replace`` so that one request costs a few
microseconds of Python, not a loop per byte through a state machine.

Packet layout (ROBOTIS e-manual, Protocol 2.0)::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAM... | CRC_L CRC_H

``LEN`` counts INST + PARAM + CRC *after* byte stuffing, and the CRC-16 (polynomial 0x8005,
initial value 0, no reflection) covers every transmitted byte from the header up to the
CRC, again after stuffing. Stuffing inserts an extra ``FD`` after every ``FF FF FD`` found
between LEN and the CRC, so a header can never appear inside a body.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

HEADER = b"\xff\xff\xfd\x00"
_HEADER_PREFIX = b"\xff\xff\xfd"
_STUFFED = b"\xff\xff\xfd\xfd"
BROADCAST_ID = 0xFE
#: Highest ID a servo may hold (0xFD..0xFF are reserved / broadcast).
MAX_SERVO_ID = 0xFC
#: Largest LEN field accepted. The SDK's own buffers are 1 KiB; anything larger is treated
#: as a corrupted length so the parser resynchronises instead of waiting for bytes forever.
MAX_LENGTH_FIELD = 4096
#: Bytes before the body: header (4) + ID (1) + LEN (2).
PREFIX_LEN = 7


class Instruction(IntEnum):
    """Instruction byte values of Protocol 2.0."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0) as Protocol 2.0 uses it; ``crc`` continues a run."""
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[(crc >> 8) ^ byte]
    return crc


def stuff(body: bytes) -> bytes:
    """Insert ``FD`` after each ``FF FF FD`` (non-overlapping, left to right, as the SDK does)."""
    return body.replace(_HEADER_PREFIX, _STUFFED) if _HEADER_PREFIX in body else body


def unstuff(body: bytes) -> bytes:
    """Inverse of :func:`stuff`."""
    return body.replace(_STUFFED, _HEADER_PREFIX) if _STUFFED in body else body


def encode_packet(servo_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A complete, stuffed, CRC-terminated packet (instruction or status)."""
    body = stuff(bytes((instruction,)) + params)
    length = len(body) + 2
    head = HEADER + bytes((servo_id, length & 0xFF, length >> 8))
    crc = crc16(body, crc16(head))
    return head + body + bytes((crc & 0xFF, crc >> 8))


def encode_status(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """A status packet (INST 0x55) with ``error`` (error number | ALERT_BIT) and ``params``."""
    return encode_packet(servo_id, Instruction.STATUS, bytes((error,)) + params)


@dataclass(frozen=True, slots=True)
class Packet:
    """One framed packet, body already un-stuffed.

    ``params`` excludes the instruction byte; for a status packet ``params[0]`` is the
    error byte. ``crc_ok`` is False for a packet whose frame was intact but whose CRC did
    not match, so a device can answer it with a CRC error as a real servo does.
    """

    servo_id: int
    instruction: int
    params: bytes
    crc_ok: bool = True

    @property
    def error(self) -> int:
        """Error byte of a status packet (0 if absent)."""
        return self.params[0] if self.params else 0

    @property
    def data(self) -> bytes:
        """Parameters after the error byte of a status packet."""
        return self.params[1:]


def decode_packet(frame: bytes) -> Packet:
    """Decode exactly one complete packet; raises ``ValueError`` if ``frame`` is not one."""
    parser = PacketParser()
    packets = parser.feed(frame)
    if len(packets) != 1 or parser.pending:
        raise ValueError(f"not exactly one packet: {frame.hex(' ')}")
    return packets[0]


class PacketParser:
    """Incremental framer for a byte stream, robust to garbage and truncation.

    ``feed`` returns the packets completed so far and keeps an incomplete tail. Bytes
    before a header are discarded; a frame with an impossible length is skipped by one
    byte and the search resumes, so one corrupted byte costs at most that one packet.
    Frames with a bad CRC are returned with ``crc_ok=False`` and the search resumes one
    byte past their header (their length field may itself be the corrupted byte).
    A real servo also drops a half-received packet after an inter-byte timeout; the pty
    transport does the same by calling :meth:`reset` when the line has been idle.
    """

    __slots__ = ("_buf",)

    def __init__(self) -> None:
        self._buf = bytearray()

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget any partial frame."""
        self._buf.clear()

    def feed(self, data: bytes | bytearray) -> list[Packet]:
        buf = self._buf
        buf += data
        packets: list[Packet] = []
        pos = 0
        while True:
            start = buf.find(HEADER, pos)
            if start < 0:
                # Keep a possible partial header (up to 3 bytes) at the very end.
                keep = 0
                for n in (3, 2, 1):
                    if len(buf) - pos >= n and buf.endswith(HEADER[:n]):
                        keep = n
                        break
                del buf[: len(buf) - keep]
                return packets
            if len(buf) - start < PREFIX_LEN:
                del buf[:start]
                return packets
            length = buf[start + 5] | (buf[start + 6] << 8)
            if length < 3 or length > MAX_LENGTH_FIELD:
                pos = start + 1
                continue
            end = start + PREFIX_LEN + length
            if len(buf) < end:
                del buf[:start]
                return packets
            crc_rx = buf[end - 2] | (buf[end - 1] << 8)
            frame = bytes(buf[start : end - 2])
            crc_ok = crc16(frame) == crc_rx
            body = unstuff(frame[PREFIX_LEN:])
            packets.append(Packet(buf[start + 4], body[0], body[1:], crc_ok))
            pos = end if crc_ok else start + 1
