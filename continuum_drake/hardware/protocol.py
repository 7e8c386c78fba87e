"""The message layouts of the device wire protocol, version ``PROTOCOL_VERSION``
(``docs/haptoct_protocol.md``): the HaptOct master and the OctArm's pressure regulators speak
the same framing (``framing``) and share HELLO, HEARTBEAT and ENABLE; each has its own STATUS
(device -> PC) and command (PC -> device).

Each message type is a ``Message``: a type code and a ``struct`` layout; ``pack`` and ``unpack``
convert between payload bytes and a dict of named fields (tuples for the 9-value fields).
``decode(frame)`` checks the payload size against the type and returns (message, fields).
"""

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Union

from continuum_drake.hardware.framing import Frame

PROTOCOL_VERSION = 2
"""Version of every layout below; a device answers HELLO of another version with the
VERSION_MISMATCH fault and stays disabled. Version 2 added OCTARM_IMU."""

CHANNELS = 9
"""Encoders (HaptOct: 3 cables x 3 sections) or regulators (OctArm: 3 muscle groups x 3)."""

IMUS = 6
"""The OctArm's IMUs (3.3.2): one at the midpoint and one at the end of each of 3 sections."""

DEVICE_HAPTOCT = 1
DEVICE_OCTARM = 2
DEVICE_KINDS = {DEVICE_HAPTOCT: "haptoct", DEVICE_OCTARM: "octarm"}

# Fault and state flags of every STATUS (uint16).
FAULT_WATCHDOG = 0x0001
"""No valid packet for the watchdog period: outputs are in their safe state."""
FAULT_DISABLED = 0x0002
"""Not enabled (at power-up, after ENABLE 0, after a watchdog trip): outputs safe."""
FAULT_DRIVER = 0x0004
"""A motor driver (Pololu G2 fault pin) or a pressure regulator reports a fault: outputs safe."""
FAULT_SENSOR = 0x0008
"""An encoder or pressure sensor reading is implausible."""
FAULT_OVERRUN = 0x0010
"""The on-board loop missed its period since the last STATUS."""
FAULT_VERSION = 0x0020
"""The PC's HELLO named another protocol version."""
FAULT_BAD_COMMAND = 0x0040
"""A command with non-finite or out-of-range values was ignored."""

FAULT_NAMES = {
    FAULT_WATCHDOG: "watchdog",
    FAULT_DISABLED: "disabled",
    FAULT_DRIVER: "driver",
    FAULT_SENSOR: "sensor",
    FAULT_OVERRUN: "overrun",
    FAULT_VERSION: "version",
    FAULT_BAD_COMMAND: "bad_command",
}
SAFE_STATE_FAULTS = FAULT_WATCHDOG | FAULT_DISABLED | FAULT_DRIVER | FAULT_VERSION
"""Flags under which the device's outputs are in their safe state (HaptOct: zero motor force;
OctArm: pressures held)."""


def fault_names(flags: int) -> list[str]:
    """The names of the set bits of ``flags`` (a STATUS's ``faults``), in bit order."""
    return [name for bit, name in FAULT_NAMES.items() if flags & bit]


@dataclass(frozen=True)
class Message:
    """One message type: ``code`` (the frame's TYPE), ``name``, and ``fields``: (name, struct
    code, count) in wire order."""

    code: int
    name: str
    fields: tuple

    def __post_init__(self):
        layout = "<" + "".join(
            f"{count}{code}" if count > 1 else code for _, code, count in self.fields
        )
        object.__setattr__(self, "_struct", struct.Struct(layout))

    @property
    def size(self) -> int:
        """Payload bytes."""
        return self._struct.size

    def pack(self, **values: Union[int, float, Sequence[float]]) -> bytes:
        """Payload bytes of ``values`` (every field by name; 9-value fields as sequences)."""
        flat = []
        for name, _, count in self.fields:
            value = values[name]
            if count > 1:
                if len(value) != count:
                    raise ValueError(
                        f"{self.name} field '{name}' needs {count} values, got {len(value)}"
                    )
                flat.extend(value)
            else:
                flat.append(value)
        return self._struct.pack(*flat)

    def unpack(self, payload: bytes) -> dict[str, Any]:
        """The dict of fields of ``payload`` (bytes of exactly ``size``)."""
        flat = self._struct.unpack(payload)
        values, k = {}, 0
        for name, _, count in self.fields:
            values[name] = flat[k] if count == 1 else flat[k : k + count]
            k += count
        return values


HELLO = Message(0x01, "HELLO", (("version", "B", 1),))
"""PC -> device: the PC's protocol version; the device answers with ``DEVICE_INFO``."""
DEVICE_INFO = Message(
    0x02,
    "DEVICE_INFO",
    (
        ("version", "B", 1),
        ("device", "B", 1),
        ("channels", "B", 1),
        ("loop_rate_hz", "H", 1),
        ("counts_per_turn", "H", 1),
        ("spool_diameter_um", "I", 1),
        ("watchdog_ms", "H", 1),
    ),
)
"""Device -> PC: what the device is (``DEVICE_KINDS``), its loop rate [Hz], the encoder
geometry (HaptOct; zeros on the OctArm) and its watchdog period [ms]."""
HEARTBEAT = Message(0x03, "HEARTBEAT", ())
"""PC -> device: keeps the watchdog fed when there is nothing to command; answered with STATUS."""
ENABLE = Message(0x04, "ENABLE", (("enable", "B", 1), ("watchdog_ms", "H", 1)))
"""PC -> device: enable (1) or disable (0) the outputs, and the watchdog period [ms] (10-1000)."""

HAPTOCT_STATUS = Message(
    0x10,
    "HAPTOCT_STATUS",
    (
        ("device_time_us", "I", 1),
        ("counts", "i", CHANNELS),
        ("limits", "H", 1),
        ("loop_rate_hz", "H", 1),
        ("faults", "H", 1),
        ("echo_seq", "H", 1),
        ("forces", "f", CHANNELS),
    ),
)
"""HaptOct -> PC, in answer to every valid packet: the device clock [us, wraps], encoder counts
from the homed rest position, limit-switch bits (``limit_names``), the on-board loop rate
measured over the last second [Hz], fault flags, the SEQ of the packet answered, and the cable
tensions the motors display [N]."""
HAPTOCT_COMMAND = Message(
    0x20, "HAPTOCT_COMMAND", (("slave_error", "f", CHANNELS), ("cable_forces", "f", CHANNELS))
)
"""PC -> HaptOct: the slave error per cable [m of master cable length] for the on-board
impedance (eq. 2.4-2.5) and extra cable forces [N] added to it (wave and model-mediated
channels; zeros for the direct channel)."""
MAX_BOUNDS = 4
HAPTOCT_BOUNDS = Message(
    0x21,
    "HAPTOCT_BOUNDS",
    (
        ("C_e", "f", 1),
        ("C_de", "f", 1),
        ("C_max", "f", 1),
        ("force_limit", "f", 1),
        ("force_rate_limit", "f", 1),
        ("l_max", "f", 3),
        ("count", "B", 1),
        ("bound_section", "B", MAX_BOUNDS),
        ("bound_axis", "B", MAX_BOUNDS),
        ("bound_side", "b", MAX_BOUNDS),
        ("bound_limit", "f", MAX_BOUNDS),
        ("bound_gain", "f", MAX_BOUNDS),
    ),
)
"""PC -> HaptOct: the on-board impedance's gains (``ImpedanceParams``) and up to ``MAX_BOUNDS``
virtual bounds (section, axis 0 = u / 1 = v, side +-1, limit [rad], gain [N/rad])."""

OCTARM_STATUS = Message(
    0x30,
    "OCTARM_STATUS",
    (
        ("device_time_us", "I", 1),
        ("pressures", "f", CHANNELS),
        ("muscle_lengths", "f", CHANNELS),
        ("faults", "H", 1),
        ("echo_seq", "H", 1),
    ),
)
"""OctArm regulators -> PC, in answer to every valid packet: device clock [us], measured muscle
pressures [Pa], muscle lengths from the string encoders [m], fault flags, SEQ answered."""
OCTARM_IMU = Message(
    0x31,
    "OCTARM_IMU",
    (
        ("device_time_us", "I", 1),
        ("angular_velocity", "f", 3 * IMUS),
        ("specific_force", "f", 3 * IMUS),
    ),
)
"""OctArm -> PC (version 2), after each OCTARM_STATUS: the device clock [us] and the IMUs'
readings, each in its segment's frame (``sensing.imu_placements`` order): gyroscopes [rad/s]
and accelerometers (specific force) [m/s^2]."""
OCTARM_SETPOINT = Message(0x40, "OCTARM_SETPOINT", (("pressures", "f", CHANNELS),))
"""PC -> OctArm regulators: pressure set points [Pa] (0 to the regulators' maximum)."""

MESSAGES = {
    m.code: m
    for m in (
        HELLO,
        DEVICE_INFO,
        HEARTBEAT,
        ENABLE,
        HAPTOCT_STATUS,
        HAPTOCT_COMMAND,
        HAPTOCT_BOUNDS,
        OCTARM_STATUS,
        OCTARM_IMU,
        OCTARM_SETPOINT,
    )
}


class ProtocolError(ValueError):
    """A valid frame whose type is unknown or whose payload has the wrong size."""


def decode(frame: Frame) -> tuple[Message, dict[str, Any]]:
    """(``Message``, fields dict) of a valid ``framing.Frame``; raises ``ProtocolError``."""
    message = MESSAGES.get(frame.kind)
    if message is None:
        raise ProtocolError(f"unknown message type 0x{frame.kind:02x}")
    if len(frame.payload) != message.size:
        raise ProtocolError(
            f"{message.name} payload of {len(frame.payload)} bytes, expected {message.size}"
        )
    return message, message.unpack(frame.payload)


def limit_names(num_sections: int = 3) -> list[str]:
    """Names of the HaptOct's limit-switch bits: bit 3i section i at its rest length, 3i + 1 at
    its maximum length, 3i + 2 at its bend stop."""
    return [
        f"section{i}_{stop}"
        for i in range(num_sections)
        for stop in ("rest", "max_length", "max_bend")
    ]
