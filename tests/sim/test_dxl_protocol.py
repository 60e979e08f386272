"""Codec tests: CRC against the e-manual and the SDK, stuffing, and the stream parser."""

from __future__ import annotations

import dynamixel_sdk as sdk
from hypothesis import given, settings
from hypothesis import strategies as st

from gelloforce.sim.dxl_protocol import (
    BROADCAST_ID,
    Instruction,
    Packet,
    PacketParser,
    crc16,
    decode_packet,
    encode_packet,
    encode_status,
    stuff,
    unstuff,
)

# e-manual, Protocol 2.0, PING example: instruction packet to ID 1.
EMANUAL_PING = bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")


class _CapturePort:
    """Records what the SDK's own encoder writes (only the two calls txPacket makes)."""

    is_using = False

    def __init__(self) -> None:
        self.written = b""

    def clearPort(self) -> None:
        pass

    def writePort(self, packet: list[int]) -> int:
        self.written = bytes(packet)
        return len(packet)


def _sdk_encode(servo_id: int, instruction: int, params: bytes) -> bytes:
    tx = [0] * (10 + len(params))
    tx[4], tx[5], tx[6], tx[7] = (
        servo_id,
        (len(params) + 3) & 0xFF,
        (len(params) + 3) >> 8,
        instruction,
    )
    tx[8 : 8 + len(params)] = list(params)
    port = _CapturePort()
    assert sdk.Protocol2PacketHandler().txPacket(port, tx) == sdk.COMM_SUCCESS
    return port.written


def test_crc_matches_emanual_ping_example() -> None:
    assert crc16(EMANUAL_PING[:-2]) == 0x4E19
    assert encode_packet(1, Instruction.PING) == EMANUAL_PING


@given(st.binary(max_size=300))
def test_crc_matches_sdk(data: bytes) -> None:
    assert crc16(data) == sdk.Protocol2PacketHandler().updateCRC(0, list(data), len(data))


@given(st.binary(max_size=200))
def test_stuffing_round_trip_and_no_header_left(body: bytes) -> None:
    stuffed = stuff(body)
    assert unstuff(stuffed) == body
    # After stuffing every FF FF FD is followed by FD, so no header can appear inside.
    assert b"\xff\xff\xfd\x00" not in stuffed


@given(st.integers(0, 252), st.sampled_from(list(Instruction)), st.binary(max_size=60))
@settings(max_examples=150)
def test_encoder_matches_sdk_and_parser_reads_sdk_packets(
    servo_id: int, instruction: int, params: bytes
) -> None:
    ours = encode_packet(servo_id, instruction, params)
    theirs = _sdk_encode(servo_id, instruction, params)
    if b"\xff\xff\xfd" not in bytes((instruction,)) + params:
        assert ours == theirs
    # dynamixel-sdk 4.1 (Python) drops its own stuffing: addStuffing builds a new list
    # that txPacket ignores, so it sends FF FF FD unstuffed. A servo still accepts it
    # (CRC covers what was sent) unless the data happens to hold FF FF FD FD.
    if b"\xff\xff\xfd\xfd" not in bytes((instruction,)) + params:
        assert decode_packet(theirs) == Packet(servo_id, instruction, params)


def test_stuffed_packet_decodes_to_original_params() -> None:
    params = b"\x84\x00\xff\xff\xfd\x01\xff\xff\xfd"
    frame = encode_packet(3, Instruction.WRITE, params)
    assert frame.count(b"\xff\xff\xfd\xfd") == 2
    assert decode_packet(frame) == Packet(3, Instruction.WRITE, params)


def test_status_packet_fields() -> None:
    packet = decode_packet(encode_status(7, 0x87, b"\x01\x02"))
    assert (packet.servo_id, packet.instruction, packet.error, packet.data) == (
        7,
        0x55,
        0x87,
        b"\x01\x02",
    )


def test_parser_skips_garbage_and_resynchronises() -> None:
    a = encode_packet(1, Instruction.PING)
    b = encode_packet(BROADCAST_ID, Instruction.SYNC_READ, b"\x7e\x00\x0a\x00\x01\x02")
    stream = b"\x00\xff\xff" + a + b"\xff\xff\xfd\x00\x05\xff\xff" + b"junk" + b
    packets = PacketParser().feed(stream)
    good = [p for p in packets if p.crc_ok]
    assert [p.instruction for p in good] == [Instruction.PING, Instruction.SYNC_READ]


def test_parser_reports_bad_crc_and_continues() -> None:
    bad = bytearray(encode_packet(2, Instruction.READ, b"\x84\x00\x04\x00"))
    bad[-1] ^= 0x01
    good = encode_packet(3, Instruction.PING)
    packets = PacketParser().feed(bytes(bad) + good)
    assert packets[0] == Packet(2, Instruction.READ, b"\x84\x00\x04\x00", crc_ok=False)
    assert packets[-1] == Packet(3, Instruction.PING, b"")


def test_parser_keeps_partial_frame_until_complete() -> None:
    frame = encode_packet(4, Instruction.WRITE, b"\x40\x00\x01")
    parser = PacketParser()
    assert parser.feed(frame[:5]) == []
    assert parser.pending == 5
    assert parser.feed(frame[5:]) == [Packet(4, Instruction.WRITE, b"\x40\x00\x01")]
    assert parser.pending == 0


@given(
    st.lists(st.binary(max_size=40), max_size=6),
    st.lists(st.integers(1, 30), min_size=1, max_size=20),
)
def test_parser_is_independent_of_chunking(payloads: list[bytes], cuts: list[int]) -> None:
    stream = b"".join(
        encode_packet(i + 1, Instruction.WRITE, b"\x66\x00" + p) for i, p in enumerate(payloads)
    )
    parser = PacketParser()
    got: list[Packet] = []
    pos = 0
    for cut in cuts * (len(stream) // max(1, sum(cuts)) + 1):
        got += parser.feed(stream[pos : pos + cut])
        pos += cut
        if pos >= len(stream):
            break
    got += parser.feed(stream[pos:])
    assert [p.params for p in got] == [b"\x66\x00" + p for p in payloads]


@given(st.binary(max_size=500))
@settings(max_examples=300)
def test_parser_never_crashes_on_garbage(data: bytes) -> None:
    parser = PacketParser()
    for packet in parser.feed(data):
        assert 0 <= packet.servo_id <= 255
    # Whatever it held back, a valid packet after it is still found.
    parser.reset()
    assert parser.feed(data + encode_packet(9, Instruction.PING))[-1] == Packet(
        9, Instruction.PING, b""
    )
