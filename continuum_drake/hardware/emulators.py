"""Device emulators as diagrams: ``AddHaptOctEmulator`` (the simulated HaptOct held by the
scripted operator, its firmware's 2.5 kHz impedance loop serving the line) and
``AddOctArmEmulator`` (the simulated OctArm, its surface, and the pressure regulators serving
the line). Paced to the wall clock behind a ``PtyPort`` they are, to a driver, the devices
themselves (``continuum-drake emulate``).
"""

from dataclasses import dataclass, replace
from typing import Optional

from pydrake.systems.framework import DiagramBuilder, LeafSystem

from continuum_drake.haptoct import HaptOctDevice, ImpedanceParams, Operator
from continuum_drake.hardware.endpoint import DeviceEndpoint
from continuum_drake.hardware.firmware import HaptOctFirmware, OctArmRegulators
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.sensing import AddSensors, Sensors
from continuum_drake.teleop import AddHaptOctDevice, AddOctArm, TeleopConfig


@dataclass(frozen=True)
class HaptOctEmulator:
    """Handles of ``AddHaptOctEmulator``."""

    haptoct_device: HaptOctDevice
    operator: Operator
    firmware: HaptOctFirmware


@dataclass(frozen=True)
class OctArmEmulator:
    """Handles of ``AddOctArmEmulator``."""

    model: PccModel
    octarm: PccPlant
    muscles: LeafSystem
    surface: Optional[LeafSystem]
    regulators: OctArmRegulators
    sensors: Sensors


def AddHaptOctEmulator(
    builder: DiagramBuilder, config: TeleopConfig, endpoint: DeviceEndpoint
) -> HaptOctEmulator:
    """Add the HaptOct of ``config`` (a ``TeleopConfig``: device dynamics, operator, intent,
    haptic rate) and its firmware serving ``endpoint``; the on-board impedance starts with
    ``ImpedanceParams()`` until the PC sends its gains. Returns ``HaptOctEmulator``."""
    device, operator = AddHaptOctDevice(builder, config)
    firmware = builder.AddNamedSystem(
        "firmware", HaptOctFirmware(endpoint, impedance=ImpedanceParams(), rate=config.haptic_rate)
    )
    builder.Connect(device.GetOutputPort("cable_lengths"), firmware.GetInputPort("cable_lengths"))
    builder.Connect(device.GetOutputPort("configuration"), firmware.GetInputPort("configuration"))
    builder.Connect(firmware.GetOutputPort("cable_forces"), device.GetInputPort("cable_forces"))
    return HaptOctEmulator(device, operator, firmware)


def AddOctArmEmulator(
    builder: DiagramBuilder,
    config: TeleopConfig,
    endpoint: DeviceEndpoint,
    time_constant: float = 0.03,
    rate: float = 500.0,
) -> OctArmEmulator:
    """Add the OctArm of ``config`` (plant, muscles, surface: ``AddOctArm``) and its pressure
    regulators (lag ``time_constant`` [s], loop ``rate`` [Hz]) serving ``endpoint``: the string
    encoders' muscle lengths, and the IMUs' readings (protocol version 2), through the sensor
    models of ``config.estimation.sensors`` (its noise; encoders, gyros and accelerometers
    always on; the regulators report their own pressures). Returns ``OctArmEmulator``."""
    model, plant, muscles, surface = AddOctArm(builder, config)
    regulators = builder.AddNamedSystem(
        "regulators",
        OctArmRegulators(
            endpoint, model.num_sections, config.muscles, time_constant=time_constant, rate=rate
        ),
    )
    suite = config.estimation.sensors
    suite = replace(
        suite,
        encoders=replace(suite.encoders, enabled=True),
        gyros=replace(suite.gyros, enabled=True),
        accelerometers=replace(suite.accelerometers, enabled=True),
        pressures=replace(suite.pressures, enabled=False),
        marker=replace(suite.marker, enabled=False),
    )
    sensors = AddSensors(builder, plant, suite)
    for channel, port in (
        ("encoders", "muscle_lengths"),
        ("gyros", "angular_velocity"),
        ("accelerometers", "specific_force"),
    ):
        builder.Connect(sensors.measurement(channel), regulators.GetInputPort(port))
    builder.Connect(regulators.GetOutputPort("pressures"), muscles.get_input_port(0))
    return OctArmEmulator(model, plant, muscles, surface, regulators, sensors)
