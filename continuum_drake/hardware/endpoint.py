"""The device's end of the wire, for the emulators: ``PtyPort`` (a pseudo-terminal a driver
opens like a USB serial device, with unplug and replug), ``FaultSchedule`` (faults injected at
the wire at given times) and ``DeviceEndpoint`` (what every device's firmware does with the
protocol: HELLO, ENABLE, the watchdog, a STATUS in answer to every poll that received a packet).
"""

import errno
import os
import random
import re
import stat
import tty
from dataclasses import dataclass
from typing import Any, Optional

from continuum_drake.hardware.framing import FrameDecoder, encode_frame
from continuum_drake.hardware.protocol import (
    DEVICE_INFO,
    ENABLE,
    FAULT_BAD_COMMAND,
    FAULT_DISABLED,
    FAULT_DRIVER,
    FAULT_VERSION,
    FAULT_WATCHDOG,
    HEARTBEAT,
    HELLO,
    PROTOCOL_VERSION,
    SAFE_STATE_FAULTS,
    Message,
    ProtocolError,
    decode,
)
from continuum_drake.validation import require_choice, require_nonnegative


class PtyPort:
    """A pseudo-terminal pair (``os.openpty``) in raw mode: the driver opens ``path`` (the
    slave side, or ``link``, a symlink to it kept current across replugs); the device reads and
    writes the master side without blocking.

    ``link`` is a path the port creates and owns: it must not exist (a file, a folder or another
    program's link is never replaced, and a stale link of an earlier run must be removed by
    hand) and its folder must; ``ValueError`` naming ``link`` otherwise. The port only ever
    removes or replaces the symlink it made itself (checked by its inode), through a temporary
    name of its own."""

    def __init__(self, link: Optional[str] = None) -> None:
        if link is not None:
            if not isinstance(link, str) or not link:
                raise ValueError(f"link must be a path (a non-empty string), got {link!r:.100}")
            folder = os.path.dirname(os.path.abspath(link))
            if not os.path.isdir(folder):
                raise ValueError(f"link {link!r}: its folder {folder!r} does not exist")
            if os.path.lexists(link):
                raise ValueError(
                    f"link {link!r} exists already: the emulator never replaces a path it did not "
                    "create (remove it, or choose another)"
                )
        self.link = link
        self._owned = None  # (st_dev, st_ino) of the symlink this port made
        self.master = self.slave = None
        self.dropped_writes = 0
        self._open()

    def _owns_link(self) -> bool:
        """True if ``link`` is still the symlink this port made."""
        if self.link is None or self._owned is None:
            return False
        try:
            status = os.lstat(self.link)
        except OSError:
            return False
        return stat.S_ISLNK(status.st_mode) and (status.st_dev, status.st_ino) == self._owned

    def _open(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.device = os.ttyname(self.slave)
        if self.link is not None:
            if os.path.lexists(self.link) and not self._owns_link():
                raise ValueError(f"link {self.link!r} was replaced by someone else: not touched")
            folder, name = os.path.split(os.path.abspath(self.link))
            for attempt in range(100):  # a temporary name of our own, never one that exists
                temporary = os.path.join(folder, f".{name}.{os.getpid()}.{attempt}.tmp")
                try:
                    os.symlink(self.device, temporary)
                    break
                except FileExistsError:
                    continue
            else:
                raise ValueError(f"link {self.link!r}: no free temporary name in {folder!r}")
            os.replace(temporary, self.link)
            status = os.lstat(self.link)
            self._owned = (status.st_dev, status.st_ino)

    @property
    def path(self) -> str:
        """What a driver opens: ``link`` if given, else the pty's device name."""
        return self.link or self.device

    @property
    def plugged(self) -> bool:
        """Whether the pty is open (not unplugged)."""
        return self.master is not None

    def read(self) -> bytes:
        """Bytes the driver sent (b"" when none or unplugged)."""
        if self.master is None:
            return b""
        try:
            return os.read(self.master, 4096)
        except BlockingIOError:
            return b""
        except OSError as error:
            if error.errno in (errno.EIO, errno.EAGAIN):  # EIO: the driver has not opened it yet
                return b""
            raise

    def write(self, data: bytes) -> None:
        """Send ``data`` to the driver; when its buffer is full (a driver that does not read) the
        rest is dropped and counted."""
        if self.master is None or not data:
            return
        try:
            written = os.write(self.master, data)
        except BlockingIOError:
            written = 0
        if written < len(data):
            self.dropped_writes += 1

    def unplug(self) -> None:
        """Close both sides: the driver's next read fails as for a USB device pulled out. The
        link goes too (the freed pty name may soon serve another program)."""
        for fd in (self.master, self.slave):
            if fd is not None:
                os.close(fd)
        self.master = self.slave = None
        if self._owns_link():
            os.unlink(self.link)
        self._owned = None

    def replug(self) -> None:
        """A new pty (a new device name; ``link`` follows it)."""
        if self.master is None:
            self._open()

    def close(self) -> None:
        """Close the pty for good (as ``unplug``)."""
        self.unplug()


FAULT_KINDS = ("unplug", "stall", "garbage", "corrupt", "drop", "driver")
"""What ``FaultSchedule`` can inject: unplug the pty for ``duration`` s; stall (the device's serial
side neither reads nor answers, while its loop and watchdog run on) for ``duration`` s; a burst of
``duration`` x 1000 random bytes (``garbage@t`` alone: 500, ``garbage@t:0`` 64); for ``duration`` s
flip one random byte of every outgoing frame (corrupt) or remove one (drop); report a motor-driver /
regulator fault for ``duration`` s (outputs safe)."""


@dataclass(frozen=True)
class Fault:
    """One injected fault: ``kind`` (``FAULT_KINDS``) at ``at`` [s] after the start, lasting
    ``duration`` [s] (garbage: bytes / 1000)."""

    kind: str
    at: float
    duration: float = 0.5

    def __post_init__(self):
        require_choice("kind", self.kind, FAULT_KINDS)
        require_nonnegative("at", self.at)
        require_nonnegative("duration", self.duration)

    def active(self, now: float) -> bool:
        """Whether the fault is on at ``now`` [s] after the start."""
        return self.at <= now < self.at + self.duration


class FaultSchedule:
    """Faults to inject, from a list of ``Fault`` or a string like
    ``"unplug@2:0.5,garbage@3:0.064,corrupt@4:0.3"`` (kind@start[:duration], seconds)."""

    def __init__(self, faults=(), seed=0, origin=0.0):
        if isinstance(faults, str):
            faults = self.parse(faults)
        self.faults = tuple(faults)
        self.rng = random.Random(seed)
        self.origin = origin
        """Clock reading [s] the faults' times count from."""
        self._done = set()

    @staticmethod
    def parse(text: str) -> list[Fault]:
        """The ``Fault``s of a string like ``"unplug@2:0.5,garbage@3"``."""
        faults = []
        for item in filter(None, (x.strip() for x in text.split(","))):
            match = re.fullmatch(r"([a-z]+)@([0-9.]+)(?::([0-9.]+))?", item)
            if match is None:
                raise ValueError(
                    f"faults: {item!r} is not kind@start[:duration] "
                    f"(kinds {', '.join(FAULT_KINDS)})"
                )
            kind, at, duration = match.groups()
            faults.append(
                Fault(kind, float(at))
                if duration is None
                else Fault(kind, float(at), float(duration))
            )
        return faults

    def active(self, kind: str, now: float) -> bool:
        """Whether a fault of ``kind`` is on at clock reading ``now`` [s]."""
        return any(f.kind == kind and f.active(now - self.origin) for f in self.faults)

    def starting(self, kind: str, now: float) -> list[Fault]:
        """The faults of ``kind`` whose start has passed and that were not returned before."""
        due = [
            f
            for f in self.faults
            if f.kind == kind and f.at <= now - self.origin and f not in self._done
        ]
        self._done.update(due)
        return due

    def mangle(self, frame: bytes, now: float) -> bytes:
        """``frame`` as the wire delivers it now (corrupt / drop faults)."""
        if self.active("corrupt", now):
            k = self.rng.randrange(len(frame))
            frame = frame[:k] + bytes([frame[k] ^ (1 << self.rng.randrange(8))]) + frame[k + 1 :]
        if self.active("drop", now):
            k = self.rng.randrange(len(frame))
            frame = frame[:k] + frame[k + 1 :]
        return frame


class DeviceEndpoint:
    """A device's protocol handling: ``poll(now)`` reads the port, answers HELLO with
    DEVICE_INFO, applies ENABLE, feeds the watchdog with every valid packet and returns the
    other valid commands as (Message, fields); ``answer(now, status_message, **fields)`` sends
    the STATUS of this poll (echoing the last SEQ received) if a packet arrived.

    ``faults`` (the flags each STATUS carries) include DISABLED until ENABLE 1, WATCHDOG once no
    valid packet came for the watchdog period (the outputs are then safe until the next
    ENABLE 1), and DRIVER while a ``driver`` fault is scheduled; ``safe`` says whether the
    outputs must be in their safe state."""

    def __init__(self, port, device, loop_rate_hz, info=None, watchdog_ms=100, schedule=None):
        self.port, self.device, self.loop_rate_hz = port, device, int(loop_rate_hz)
        self.info = {"counts_per_turn": 0, "spool_diameter_um": 0, **(info or {})}
        self.watchdog = watchdog_ms / 1e3
        self.schedule = FaultSchedule() if schedule is None else schedule
        self.decoder = FrameDecoder()
        self.enabled = False
        self.tripped = False
        self.version_ok = True
        self.bad_command = False
        self.bad_enable = False
        self.last_valid = None
        self.echo_seq = 0
        self.pending_answer = False
        self.received = 0
        self.sent = 0
        self._seq = 0
        self._now = None

    @property
    def faults(self) -> int:
        """The fault flags the next STATUS carries."""
        flags = 0
        if not self.enabled:
            flags |= FAULT_DISABLED
        if self.tripped:
            flags |= FAULT_WATCHDOG
        if self._now is not None and self.schedule.active("driver", self._now):
            flags |= FAULT_DRIVER
        if not self.version_ok:
            flags |= FAULT_VERSION
        if self.bad_command or self.bad_enable:
            flags |= FAULT_BAD_COMMAND
        return flags

    @property
    def safe(self) -> bool:
        """True when the outputs must be safe (disabled, watchdog, driver fault, wrong version)."""
        return bool(self.faults & SAFE_STATE_FAULTS)

    def _inject(self, now):
        for _ in self.schedule.starting("unplug", now):
            self.port.unplug()
        if not self.port.plugged and not self.schedule.active("unplug", now):
            self.port.replug()
            self.decoder.reset()
        for fault in self.schedule.starting("garbage", now):
            count = max(1, int(round(1000 * fault.duration))) if fault.duration else 64
            self.port.write(bytes(self.schedule.rng.randrange(256) for _ in range(count)))

    def poll(self, now: float) -> list[tuple[Message, dict[str, Any]]]:
        """Handle the packets received; returns the commands other than HELLO, ENABLE and
        HEARTBEAT, in order."""
        self._now = now
        self._inject(now)
        commands = []
        stalled = self.schedule.active(
            "stall", now
        )  # the device's serial side hangs; its loop runs on
        data = b"" if stalled else self.port.read()
        if data:
            for frame in self.decoder.feed(data):
                try:
                    message, values = decode(frame)
                except ProtocolError:
                    continue
                self.received += 1
                self.last_valid = now
                self.echo_seq = frame.seq
                self.pending_answer = True
                if message is HELLO:
                    self.version_ok = values["version"] == PROTOCOL_VERSION
                    if not self.version_ok:
                        self.enabled = False
                    self._send(
                        DEVICE_INFO,
                        now,
                        version=PROTOCOL_VERSION,
                        device=self.device,
                        channels=9,
                        loop_rate_hz=self.loop_rate_hz,
                        watchdog_ms=int(round(1e3 * self.watchdog)),
                        **self.info,
                    )
                elif message is ENABLE:
                    if not 10 <= values["watchdog_ms"] <= 1000:
                        self.bad_enable = True  # ignored: the device stays as it is
                        continue
                    self.watchdog = values["watchdog_ms"] / 1e3
                    self.enabled = bool(values["enable"]) and self.version_ok
                    if self.enabled:
                        self.tripped = False
                elif message is not HEARTBEAT:
                    commands.append((message, values))
        if self.enabled and self.last_valid is not None and now - self.last_valid > self.watchdog:
            self.enabled, self.tripped = False, True
        return commands

    def answer(
        self, now: float, status_message: Message, extra_faults: int = 0, **values: Any
    ) -> None:
        """Send the STATUS of this poll (its fault flags: ``faults`` | ``extra_faults``) if a
        packet arrived since the last answer."""
        if not self.pending_answer or self.schedule.active("stall", now):
            return
        self.pending_answer = False
        self._send(
            status_message, now, echo_seq=self.echo_seq, faults=self.faults | extra_faults, **values
        )

    def report(self, now: float, message: Message, **values: Any) -> None:
        """Send one more device -> PC frame of this poll (after ``answer``: e.g. OCTARM_IMU),
        unless the line is stalled by an injected fault."""
        if not self.schedule.active("stall", now):
            self._send(message, now, **values)

    def _send(self, message, now, **values):
        self._seq = (self._seq + 1) & 0xFFFF
        self.sent += 1
        self.port.write(
            self.schedule.mangle(encode_frame(message.code, self._seq, message.pack(**values)), now)
        )
        if message is not DEVICE_INFO:
            self.bad_enable = False  # reported once
