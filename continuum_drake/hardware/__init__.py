"""Real devices on serial lines, and emulators of them (``docs/haptoct_protocol.md``; needs the
``hardware`` extra, pyserial). ``drivers``: ``HaptOctSerial`` and ``OctArmValves``, the
``LeafSystem``s that stand for the simulated HaptOct and OctArm in a diagram; ``client``: the
session with one device; ``firmware``, ``endpoint`` and ``emulators``: the devices' firmware run
against a simulation on a pseudo-terminal."""

from continuum_drake.hardware.client import (
    DEFAULT_BAUDRATE,
    SESSION_STATES,
    DeviceClient,
    LinkErrors,
)
from continuum_drake.hardware.drivers import LINK_STATUS_FIELDS, HaptOctSerial, OctArmValves
from continuum_drake.hardware.emulators import (
    AddHaptOctEmulator,
    AddOctArmEmulator,
    HaptOctEmulator,
    OctArmEmulator,
)
from continuum_drake.hardware.endpoint import (
    FAULT_KINDS,
    DeviceEndpoint,
    Fault,
    FaultSchedule,
    PtyPort,
)
from continuum_drake.hardware.firmware import HaptOctFirmware, OctArmRegulators

__all__ = [
    "DEFAULT_BAUDRATE",
    "FAULT_KINDS",
    "LINK_STATUS_FIELDS",
    "SESSION_STATES",
    "AddHaptOctEmulator",
    "AddOctArmEmulator",
    "DeviceClient",
    "DeviceEndpoint",
    "Fault",
    "FaultSchedule",
    "HaptOctEmulator",
    "HaptOctFirmware",
    "HaptOctSerial",
    "LinkErrors",
    "OctArmEmulator",
    "OctArmRegulators",
    "OctArmValves",
    "PtyPort",
]
