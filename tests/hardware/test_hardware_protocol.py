"""The device wire protocol: CRC-16 against a bitwise reference, every message's layout, and the
decoder's resynchronisation after garbage, corrupted, dropped and split bytes."""

import random
import struct

import pytest

from continuum_drake.hardware.endpoint import FaultSchedule
from continuum_drake.hardware.framing import (
    MAX_PAYLOAD,
    START,
    FrameDecoder,
    crc16,
    encode_frame,
    frame_size,
    sequence_gap,
)
from continuum_drake.hardware.protocol import (
    HAPTOCT_COMMAND,
    HAPTOCT_STATUS,
    MESSAGES,
    ProtocolError,
    decode,
    fault_names,
    limit_names,
)


def bitwise_crc16(data):
    """CRC-16/CCITT-FALSE bit by bit, from its definition (polynomial 0x1021, initial 0xFFFF)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def test_crc16_is_ccitt_false_check_value_and_matches_the_bitwise_definition():
    assert crc16(b"123456789") == 0x29B1  # the catalogued check value of CRC-16/CCITT-FALSE
    rng = random.Random(1)
    for size in (0, 1, 2, 7, 64, 255):
        data = bytes(rng.randrange(256) for _ in range(size))
        assert crc16(data) == bitwise_crc16(data)


def random_fields(message, rng):
    values = {}
    for name, code, count in message.fields:
        if code == "f":
            draw = lambda: struct.unpack("<f", struct.pack("<f", rng.uniform(-10, 10)))[0]  # noqa: E731
        elif code == "b":
            draw = lambda: rng.randrange(-128, 128)  # noqa: E731
        else:
            bits = {"B": 8, "H": 16, "I": 32, "i": 31}[code]
            draw = lambda bits=bits: rng.randrange(2**bits)  # noqa: E731
        values[name] = draw() if count == 1 else tuple(draw() for _ in range(count))
    return values


@pytest.mark.parametrize("message", list(MESSAGES.values()), ids=lambda m: m.name)
def test_every_message_survives_a_frame_round_trip(message):
    rng = random.Random(message.code)
    values = random_fields(message, rng)
    frame = encode_frame(message.code, 513, message.pack(**values))
    assert len(frame) == frame_size(message.size) and frame[0] == START
    (decoded,) = FrameDecoder().feed(frame)
    assert decoded.seq == 513
    kind, fields = decode(decoded)
    assert kind is message and fields == values


def status_frame(seq):
    payload = HAPTOCT_STATUS.pack(
        device_time_us=seq,
        counts=[seq] * 9,
        limits=0,
        loop_rate_hz=2500,
        faults=0,
        echo_seq=seq,
        forces=[0.0] * 9,
    )
    return encode_frame(HAPTOCT_STATUS.code, seq, payload)


def test_frames_fed_a_byte_at_a_time_decode_in_order():
    stream = b"".join(status_frame(k) for k in range(5))
    decoder = FrameDecoder()
    seqs = [f.seq for byte in stream for f in decoder.feed(bytes([byte]))]
    assert seqs == [0, 1, 2, 3, 4] and decoder.errors.skipped_bytes == 0


def test_garbage_between_frames_is_skipped_and_counted_even_with_start_bytes_in_it():
    rng = random.Random(3)
    garbage = bytes([START, 0x05, 0x10, 0, 0]) + bytes(rng.randrange(256) for _ in range(300))
    decoder = FrameDecoder()
    frames = decoder.feed(status_frame(1) + garbage + status_frame(2) + status_frame(3))
    assert [f.seq for f in frames][-2:] == [2, 3] and frames[0].seq == 1
    assert decoder.errors.skipped_bytes >= len(garbage) - 10 and decoder.errors.bad_crc >= 1


@pytest.mark.parametrize("position", [0, 1, 2, 4, 30, 90])
def test_a_corrupted_byte_costs_only_its_frame(position):
    frames = [bytearray(status_frame(k)) for k in range(3)]
    frames[1][position] ^= 0x40
    decoder = FrameDecoder()
    seqs = [f.seq for f in decoder.feed(b"".join(frames))]
    assert seqs == [0, 2]
    assert decoder.errors.skipped_bytes > 0


@pytest.mark.parametrize("position", [0, 1, 3, 45, 90])
def test_a_dropped_byte_costs_at_most_its_frame(position):
    frames = [status_frame(k) for k in range(4)]
    frames[1] = frames[1][:position] + frames[1][position + 1 :]
    seqs = [f.seq for f in FrameDecoder().feed(b"".join(frames))]
    assert seqs[0] == 0 and seqs[-2:] == [2, 3] and 1 not in seqs


def test_an_impossible_length_is_a_framing_error_not_a_wait():
    decoder = FrameDecoder()
    frames = decoder.feed(bytes([START, MAX_PAYLOAD + 1, 0x10]) + status_frame(9))
    assert [f.seq for f in frames] == [9] and decoder.errors.bad_length == 1


def test_random_corruption_never_raises_and_every_accepted_frame_is_a_sent_one():
    rng = random.Random(5)
    sent = [status_frame(k) for k in range(200)]
    wire = bytearray(b"".join(sent))
    for _ in range(100):
        wire[rng.randrange(len(wire))] = rng.randrange(256)
    decoder = FrameDecoder()
    received = []
    k = 0
    while k < len(wire):
        step = rng.randrange(1, 64)
        received += decoder.feed(bytes(wire[k : k + step]))
        k += step
    assert 100 < len(received) < 200
    assert all(encode_frame(f.kind, f.seq, f.payload) == sent[f.seq] for f in received)


def test_decode_rejects_unknown_types_and_wrong_sizes():
    from continuum_drake.hardware.framing import Frame

    with pytest.raises(ProtocolError, match="unknown message type 0x7f"):
        decode(Frame(0x7F, 0, b""))
    with pytest.raises(ProtocolError, match="HAPTOCT_COMMAND payload of 3 bytes, expected 72"):
        decode(Frame(HAPTOCT_COMMAND.code, 0, b"abc"))
    with pytest.raises(ValueError, match="slave_error"):
        HAPTOCT_COMMAND.pack(slave_error=[0.0] * 8, cable_forces=[0.0] * 9)


def test_sequence_gaps_wrap_at_16_bits():
    assert sequence_gap(None, 5) == 0
    assert sequence_gap(5, 6) == 0
    assert sequence_gap(5, 9) == 3
    assert sequence_gap(65535, 0) == 0
    assert sequence_gap(65534, 1) == 2


def test_names_of_flags_and_limit_bits():
    assert fault_names(0x0005) == ["watchdog", "driver"]
    assert limit_names(1) == ["section0_rest", "section0_max_length", "section0_max_bend"]


def test_fault_schedule_parses_and_rejects_bad_items():
    schedule = FaultSchedule("unplug@2:0.5, garbage@3,corrupt@4:0.2", origin=10.0)
    assert [f.kind for f in schedule.faults] == ["unplug", "garbage", "corrupt"]
    assert schedule.active("unplug", 12.2) and not schedule.active("unplug", 12.6)
    with pytest.raises(ValueError, match="kind@start"):
        FaultSchedule("unplug-2")
    with pytest.raises(ValueError, match="kind must be one of"):
        FaultSchedule("explode@1")
