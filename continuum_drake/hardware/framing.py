"""Framed binary packets on a serial line (``docs/haptoct_protocol.md``).

A frame is ``START (0xA5) | LENGTH | TYPE | SEQ (uint16) | PAYLOAD (LENGTH bytes) | CRC``, all
multi-byte fields little-endian. CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value
0xFFFF, no reflection; ``binascii.crc_hqx``) over LENGTH, TYPE, SEQ and PAYLOAD. ``FrameDecoder``
takes the byte stream in arbitrary pieces, returns the valid frames and counts what it skipped;
after any error it resynchronises on the next start byte, so a dropped, corrupted or garbage
byte costs at most the frame it falls in.
"""

import binascii
import struct
from dataclasses import dataclass, field
from typing import Optional

START = 0xA5
"""First byte of every frame."""

HEADER_SIZE = 5
"""START, LENGTH, TYPE and SEQ."""

CRC_SIZE = 2

MAX_PAYLOAD = 200
"""Longest payload [bytes] a frame may carry; a LENGTH above it is a framing error."""

_HEADER = struct.Struct("<BBBH")
_CRC = struct.Struct("<H")


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (bytes): polynomial 0x1021, initial value 0xFFFF."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode_frame(kind: int, seq: int, payload: bytes = b"") -> bytes:
    """The frame (bytes) of message type ``kind`` (0-255), sequence number ``seq`` (taken mod
    2^16) and ``payload`` (at most ``MAX_PAYLOAD`` bytes)."""
    if not 0 <= kind <= 255:
        raise ValueError(f"kind must be a byte (0-255), got {kind}")
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload must be at most {MAX_PAYLOAD} bytes, got {len(payload)}")
    body = _HEADER.pack(START, len(payload), kind, seq & 0xFFFF)[1:] + payload
    return bytes([START]) + body + _CRC.pack(crc16(body))


def frame_size(payload_size: int) -> int:
    """Bytes on the wire of a frame with ``payload_size`` payload bytes."""
    return HEADER_SIZE + payload_size + CRC_SIZE


@dataclass(frozen=True)
class Frame:
    """One valid frame: its type, sequence number and payload."""

    kind: int
    seq: int
    payload: bytes


@dataclass
class FrameErrors:
    """What a ``FrameDecoder`` has skipped so far (each a count)."""

    skipped_bytes: int = 0
    """Bytes outside any frame (garbage, or the rest of a broken frame)."""
    bad_crc: int = 0
    """Frames whose CRC did not match (corrupted or dropped bytes)."""
    bad_length: int = 0
    """Headers whose LENGTH exceeds ``MAX_PAYLOAD``."""

    @property
    def total(self) -> int:
        """Frames lost to errors (``bad_crc`` + ``bad_length``)."""
        return self.bad_crc + self.bad_length


@dataclass
class FrameDecoder:
    """Splits a byte stream into valid ``Frame``s (``feed``), counting errors in ``errors``."""

    errors: FrameErrors = field(default_factory=FrameErrors)
    _buffer: bytearray = field(default_factory=bytearray, repr=False)

    def feed(self, data: bytes) -> list[Frame]:
        """Append ``data`` (bytes) and return the list of frames completed by it, in order."""
        buffer = self._buffer
        buffer += data
        frames = []
        errors = self.errors
        while buffer:
            start = buffer.find(START)
            if start < 0:
                errors.skipped_bytes += len(buffer)
                buffer.clear()
                break
            if start:
                errors.skipped_bytes += start
                del buffer[:start]
            if len(buffer) < HEADER_SIZE:
                break
            length = buffer[1]
            if length > MAX_PAYLOAD:
                errors.bad_length += 1
                errors.skipped_bytes += 1
                del buffer[:1]
                continue
            end = HEADER_SIZE + length
            if len(buffer) < end + CRC_SIZE:
                break
            if crc16(bytes(buffer[1:end])) != buffer[end] | (buffer[end + 1] << 8):
                errors.bad_crc += 1
                errors.skipped_bytes += 1
                del buffer[:1]
                continue
            frames.append(
                Frame(buffer[2], buffer[3] | (buffer[4] << 8), bytes(buffer[HEADER_SIZE:end]))
            )
            del buffer[: end + CRC_SIZE]
        return frames

    def reset(self) -> None:
        """Forget any partial frame (after a reconnection); the error counts stay."""
        self._buffer.clear()


def sequence_gap(previous: Optional[int], seq: int) -> int:
    """Frames missing between sequence numbers ``previous`` and ``seq`` (mod 2^16; 0 when
    ``seq`` follows ``previous``; None for no previous frame)."""
    if previous is None:
        return 0
    return (seq - previous - 1) & 0xFFFF
