"""The PC's end of a device's serial line: ``SerialConnection`` (pyserial, non-blocking, reopens
itself after an unplug) and ``DeviceClient`` (the protocol session: HELLO, configuration,
ENABLE, commands, STATUS, and every error counted and logged). ``HaptOctSerial`` and
``OctArmValves`` wrap one each; a benchmark or a script can use them without Drake.

Nothing here raises for what arrives on the wire: a bad byte, frame or device becomes a count
in ``LinkErrors``, a line in the ``continuum_drake.hardware`` log and a state of the session.
"""

import logging
import math
import os
import time
from dataclasses import dataclass, field, fields
from typing import Any

import serial

from continuum_drake.hardware.framing import FrameDecoder, encode_frame, sequence_gap
from continuum_drake.hardware.protocol import (
    DEVICE_INFO,
    DEVICE_KINDS,
    ENABLE,
    FAULT_BAD_COMMAND,
    FAULT_DISABLED,
    FAULT_DRIVER,
    FAULT_OVERRUN,
    FAULT_SENSOR,
    FAULT_VERSION,
    FAULT_WATCHDOG,
    HEARTBEAT,
    HELLO,
    PROTOCOL_VERSION,
    Message,
    ProtocolError,
    decode,
    fault_names,
)
from continuum_drake.validation import require, require_choice, require_positive, require_str

LOG = logging.getLogger("continuum_drake.hardware")

DEFAULT_BAUDRATE = 2_000_000
"""Baud rate the drivers ask for (the Arduino Due's native USB port ignores it; a pty too)."""

MAX_QUEUED = 1024
"""Bytes the PC lets wait in its output buffer (about 13 commands) before it drops a frame."""

SERIOUS_FAULTS = FAULT_DRIVER | FAULT_SENSOR | FAULT_VERSION | FAULT_BAD_COMMAND
"""Device flags logged as errors and counted in ``LinkErrors.device_faults``."""

SESSION_STATES = ("disconnected", "handshake", "ready", "incompatible")
"""``DeviceClient.state``: no port; port open, waiting for DEVICE_INFO; enabled and commanding;
the device speaks another protocol version or is another kind of device (never enabled)."""


class SerialConnection:
    """A serial port at ``path`` opened with pyserial in non-blocking mode. ``read`` and
    ``write`` never raise: an I/O error (the device was unplugged) closes the port, counts a
    disconnect, and ``open_if_due`` tries ``path`` again every ``retry_period`` [s]."""

    def __init__(self, path, baudrate=DEFAULT_BAUDRATE, retry_period=0.2):
        require_str("path", path, nonempty=True)
        require_positive("baudrate", baudrate)
        require_positive("retry_period", retry_period)
        self.path, self.baudrate, self.retry_period = path, int(baudrate), retry_period
        self.port = None
        self.disconnects = 0
        self.connects = 0
        self.write_errors = 0
        self._next_try = -float("inf")
        self.last_error = ""

    @property
    def connected(self) -> bool:
        """Whether the port is open."""
        return self.port is not None

    def open_if_due(self, now: float) -> bool:
        """Open the port if closed and ``retry_period`` has passed since the last try; returns
        True when it has just been opened."""
        if self.port is not None or now < self._next_try:
            return False
        self._next_try = now + self.retry_period
        try:
            self.port = serial.Serial(
                self.path, self.baudrate, timeout=0, write_timeout=0, exclusive=True
            )
        except (serial.SerialException, OSError, ValueError) as error:
            self.last_error = str(error)
            return False
        self.connects += 1
        return True

    def read(self) -> bytes:
        """The bytes waiting (b"" when none or closed)."""
        if self.port is None:
            return b""
        try:
            waiting = self.port.in_waiting
            return self.port.read(waiting) if waiting else b""
        except (serial.SerialException, OSError) as error:
            self._lost(error)
            return b""

    def write(self, data: bytes) -> bool:
        """Send ``data`` without blocking (one ``os.write``: pyserial's own write loops while a
        device that does not read keeps the buffer full); returns False, and counts a write
        error, when the output buffer already holds more than ``MAX_QUEUED`` bytes or not all
        of ``data`` could be written (a partial frame is resynchronised by the device)."""
        if self.port is None:
            return False
        try:
            if self.port.out_waiting > MAX_QUEUED:
                written = 0
            else:
                written = os.write(self.port.fd, data)
        except BlockingIOError:
            written = 0
        except (serial.SerialException, OSError) as error:
            self._lost(error)
            return False
        if written != len(data):
            self.write_errors += 1
            return False
        return True

    def _lost(self, error):
        self.last_error = str(error)
        self.close()
        self.disconnects += 1

    def close(self) -> None:
        """Close the port (if open)."""
        if self.port is not None:
            try:
                self.port.close()
            except (serial.SerialException, OSError):
                pass
            self.port = None


@dataclass
class LinkErrors:
    """Every error of a device link so far (counts)."""

    skipped_bytes: int = 0
    bad_crc: int = 0
    bad_length: int = 0
    protocol_errors: int = 0
    """Valid frames of an unknown type or a wrong payload size."""
    lost_frames: int = 0
    """Gaps in the device's sequence numbers."""
    stalls: int = 0
    """Times the device went silent for longer than the stall timeout while connected."""
    disconnects: int = 0
    write_errors: int = 0
    device_faults: int = 0
    """Times the device's flags gained one of ``SERIOUS_FAULTS``."""
    overruns: int = 0
    """STATUS frames reporting that the on-board loop missed its period."""

    def as_list(self) -> list[int]:
        """The counts in field order."""
        return [getattr(self, f.name) for f in fields(self)]


def _all_finite(values: dict) -> bool:
    """Whether every number of a decoded message's fields is finite."""
    return all(
        math.isfinite(x)
        for value in values.values()
        for x in (value if isinstance(value, tuple) else (value,))
    )


@dataclass
class DeviceClient:
    """The protocol session with one device of kind ``device`` ("haptoct" or "octarm") at
    ``path``: ``poll(now)`` reads, decodes and answers, and returns the STATUS dicts received;
    ``command(message, **fields)`` sends once the session is ``ready``.

    On each (re)connection it sends HELLO every ``retry_period`` until DEVICE_INFO arrives, then
    the frames of ``configure()`` (e.g. the impedance gains) and ENABLE with ``watchdog_ms``. A
    STATUS that reports a watchdog trip or DISABLED while ready re-sends ENABLE (at most every
    ``retry_period``): the device is re-armed only by a PC that is talking to it. A silence
    longer than ``stall_timeout`` [s] counts a stall; ``stalled`` stays True until the device
    answers again."""

    path: str
    device: str
    status_message: object
    configure: object = lambda: []
    reports: tuple = ()
    """Other device -> PC messages to take (e.g. ``OCTARM_IMU``): the newest fields of each
    are in ``latest_reports`` by name, and ``report_counts`` counts them."""
    watchdog_ms: int = 100
    stall_timeout: float = 0.05
    retry_period: float = 0.2
    baudrate: int = DEFAULT_BAUDRATE
    state: str = field(default="disconnected", init=False)
    info: dict = field(default=None, init=False)
    errors: LinkErrors = field(default_factory=LinkErrors, init=False)
    round_trip: float = field(default=float("nan"), init=False)
    last_frame_time: float = field(default=-float("inf"), init=False)
    faults: int = field(default=0, init=False)
    stalled: bool = field(default=False, init=False)
    latest_reports: dict = field(default_factory=dict, init=False)
    report_counts: dict = field(default_factory=dict, init=False)

    def __post_init__(self):
        require_choice("device", self.device, tuple(DEVICE_KINDS.values()))
        require(
            "watchdog_ms",
            self.watchdog_ms,
            lambda x: int(x) == x and 10 <= x <= 1000,
            "an integer in [10, 1000]",
        )
        require_positive("stall_timeout", self.stall_timeout)
        self.connection = SerialConnection(self.path, self.baudrate, self.retry_period)
        self.decoder = FrameDecoder()
        self._seq = 0
        self._sent_at = [float("nan")] * 65536
        self._device_seq = None
        self._next_hello = 0.0
        self._next_enable = 0.0
        self._retry_incompatible = 0.0

    @property
    def ready(self) -> bool:
        """Whether the session is ``ready`` (enabled and commanding)."""
        return self.state == "ready"

    def _send(self, message, now, **values):
        self._seq = (self._seq + 1) & 0xFFFF
        self._sent_at[self._seq] = now
        if not self.connection.write(encode_frame(message.code, self._seq, message.pack(**values))):
            self.errors.write_errors = self.connection.write_errors
            return False
        return True

    def command(self, message: Message, now: float, **values: Any) -> bool:
        """Send ``message`` with ``values`` if the session is ready; returns whether it was sent."""
        return self.ready and self._send(message, now, **values)

    def heartbeat(self, now: float) -> bool:
        """Feed the device's watchdog without commanding anything."""
        return self.ready and self._send(HEARTBEAT, now)

    def poll(self, now: float) -> list[dict[str, Any]]:
        """Handle everything the device sent since the last call; returns the list of its STATUS
        field dicts, oldest first."""
        link = self.connection
        if not link.connected:
            if self.state != "disconnected":
                self._set_state("disconnected", f"{self.path}: lost ({link.last_error})")
                self.errors.disconnects = link.disconnects
            if not link.open_if_due(now):
                return []
            self.decoder.reset()
            self._device_seq = None
            self.last_frame_time = now
            self.stalled = False
            self._set_state("handshake", f"{self.path}: opened; waiting for the device")
            self._next_hello = now
        if self.state == "handshake" and now >= self._next_hello:
            self._next_hello = now + self.retry_period
            self._send(HELLO, now, version=PROTOCOL_VERSION)
        data = link.read()
        if not link.connected:  # unplugged during the read
            return self.poll(now)
        statuses = []
        if data:
            before = (
                self.decoder.errors.skipped_bytes,
                self.decoder.errors.bad_crc,
                self.decoder.errors.bad_length,
            )
            frames = self.decoder.feed(data)
            self._count_frame_errors(before)
            for frame in frames:
                self._handle(frame, now, statuses)
        if self.state == "incompatible" and now >= self._retry_incompatible:
            link.close()  # perhaps another device is plugged in at this path next time
            self._set_state(
                "disconnected", f"{self.path}: closed the incompatible device; retrying"
            )
            return statuses
        if link.connected and self.state in ("handshake", "ready"):
            silent = now - self.last_frame_time > self.stall_timeout
            if silent and not self.stalled:
                self.stalled = True
                self.errors.stalls += 1
                LOG.warning(
                    "%s: device silent for more than %.0f ms (stall %d)",
                    self.path,
                    1e3 * self.stall_timeout,
                    self.errors.stalls,
                )
        return statuses

    def _count_frame_errors(self, before):
        e = self.decoder.errors
        skipped, crc, length = (
            e.skipped_bytes - before[0],
            e.bad_crc - before[1],
            e.bad_length - before[2],
        )
        if skipped or crc or length:
            self.errors.skipped_bytes, self.errors.bad_crc, self.errors.bad_length = (
                e.skipped_bytes,
                e.bad_crc,
                e.bad_length,
            )
            LOG.warning(
                "%s: %d bytes skipped, %d bad CRC, %d bad length (totals %d, %d, %d)",
                self.path,
                skipped,
                crc,
                length,
                e.skipped_bytes,
                e.bad_crc,
                e.bad_length,
            )

    def _handle(self, frame, now, statuses):
        try:
            message, values = decode(frame)
        except ProtocolError as error:
            self.errors.protocol_errors += 1
            LOG.warning(
                "%s: %s (protocol errors %d)", self.path, error, self.errors.protocol_errors
            )
            return
        gap = sequence_gap(self._device_seq, frame.seq)
        if gap and gap < 0x8000:
            self.errors.lost_frames += gap
        self._device_seq = frame.seq
        self.last_frame_time = now
        if self.stalled:
            self.stalled = False
            LOG.warning("%s: device answering again", self.path)
        if message is DEVICE_INFO:
            self._on_info(values, now)
        elif message is self.status_message:
            if not _all_finite(values):
                self.errors.protocol_errors += 1
                LOG.warning(
                    "%s: %s with non-finite values dropped (protocol errors %d)",
                    self.path,
                    message.name,
                    self.errors.protocol_errors,
                )
                return
            self._on_status(values, now)
            statuses.append(values)
        elif message in self.reports:
            if not _all_finite(values):
                self.errors.protocol_errors += 1
                LOG.warning("%s: %s with non-finite values dropped", self.path, message.name)
                return
            self.latest_reports[message.name] = values
            self.report_counts[message.name] = self.report_counts.get(message.name, 0) + 1
        else:
            self.errors.protocol_errors += 1
            LOG.warning("%s: unexpected %s from the device", self.path, message.name)

    def _on_info(self, values, now):
        kind = DEVICE_KINDS.get(values["device"], f"unknown device {values['device']}")
        if values["version"] != PROTOCOL_VERSION or kind != self.device:
            self._retry_incompatible = now + 5 * self.retry_period
            self._set_state(
                "incompatible",
                f"{self.path}: device is {kind} with protocol version "
                f"{values['version']}; expected {self.device}, version {PROTOCOL_VERSION}",
                level=logging.ERROR,
            )
            return
        self.info = values
        for message, fields_ in self.configure():
            self._send(message, now, **fields_)
        self._send(ENABLE, now, enable=1, watchdog_ms=int(self.watchdog_ms))
        self._next_enable = now + self.retry_period
        self._set_state(
            "ready",
            f"{self.path}: {kind} ready (loop {values['loop_rate_hz']} Hz, "
            f"watchdog {self.watchdog_ms} ms)",
        )

    def _on_status(self, values, now):
        sent = self._sent_at[values["echo_seq"]]
        if sent == sent:
            self.round_trip = now - sent
        faults = values["faults"]
        if faults & FAULT_OVERRUN:
            self.errors.overruns += 1
        serious = faults & SERIOUS_FAULTS
        if (faults ^ self.faults) & ~FAULT_OVERRUN:
            if serious & ~self.faults:
                self.errors.device_faults += 1
            level = logging.ERROR if serious else logging.INFO
            LOG.log(
                level,
                "%s: device flags %s",
                self.path,
                fault_names(faults & ~FAULT_OVERRUN) or ["none"],
            )
        self.faults = faults
        if (
            self.state == "ready"
            and faults & (FAULT_WATCHDOG | FAULT_DISABLED)
            and now >= self._next_enable
        ):
            self._next_enable = now + self.retry_period
            for message, fields_ in self.configure():  # a device that reset has lost them
                self._send(message, now, **fields_)
            self._send(ENABLE, now, enable=1, watchdog_ms=int(self.watchdog_ms))

    def _set_state(self, state, text, level=logging.INFO):
        self.state = state
        LOG.log(level, text)

    def close(self) -> None:
        """Disable the device (best effort) and close the port."""
        if self.ready:
            self._send(ENABLE, time.monotonic(), enable=0, watchdog_ms=int(self.watchdog_ms))
        self.connection.close()
        self.state = "disconnected"
