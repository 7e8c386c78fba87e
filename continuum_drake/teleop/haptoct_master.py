"""The HaptOct side of the Fig. 2.7 loop: ``AddHaptOctDevice`` (the device and the operator's
hand) and ``AddHaptOctMaster`` (with the impedance display and the master kinematics scaled to
the slave's sections), returning ``HaptOctMaster`` handles.

What the master leaves unconnected is what a channel connects: ``impedance.slave_error`` (3N,
master cable-length error [m]) and ``haptoct_device.cable_forces`` (3N [N]: what the device
displays).
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder, InputPort, LeafSystem, OutputPort
from pydrake.systems.primitives import Adder, ConstantVectorSource

from continuum_drake.haptoct import (
    HaptOctDevice,
    HaptOctImpedance,
    MasterKinematics,
    Operator,
    default_scaling,
)
from continuum_drake.params import HAPTOCT

if TYPE_CHECKING:
    from continuum_drake.teleop.config import TeleopConfig


@dataclass(frozen=True)
class HaptOctMaster:
    """Handles of ``AddHaptOctMaster``. With a real device (``hardware.HaptOctSerial``),
    ``haptoct_device`` is the driver, the impedance runs on the device and ``operator`` and
    ``impedance`` are None."""

    haptoct_device: LeafSystem
    operator: Optional[Operator]
    impedance: Optional[HaptOctImpedance]
    master_kinematics: MasterKinematics

    @property
    def simulated(self) -> bool:
        return self.impedance is not None

    def slave_error_input(self) -> InputPort:
        """The input port of the slave error the display renders (3N [m] of master cable length)."""
        return (self.impedance if self.simulated else self.haptoct_device).GetInputPort(
            "slave_error"
        )

    def display_forces(
        self, builder: DiagramBuilder, extra: Optional[OutputPort] = None
    ) -> Optional[Adder]:
        """Connect what the device displays: the impedance's forces, plus the output port
        ``extra`` (3N [N], None: nothing) summed by an ``Adder`` named "cable_force_sum"
        (returned; None without ``extra``). On a real device the impedance runs on board and
        ``extra`` (or zeros, "no_force_command") goes to its ``cable_forces`` input."""
        device = self.haptoct_device
        if not self.simulated:
            if extra is None:
                extra = builder.AddNamedSystem(
                    "no_force_command",
                    ConstantVectorSource(np.zeros(device.GetInputPort("cable_forces").size())),
                ).get_output_port(0)
            builder.Connect(extra, device.GetInputPort("cable_forces"))
            return None
        if extra is None:
            builder.Connect(
                self.impedance.GetOutputPort("cable_forces"), device.GetInputPort("cable_forces")
            )
            return None
        total = builder.AddNamedSystem(
            "cable_force_sum", Adder(2, device.GetInputPort("cable_forces").size())
        )
        builder.Connect(self.impedance.GetOutputPort("cable_forces"), total.get_input_port(0))
        builder.Connect(extra, total.get_input_port(1))
        builder.Connect(total.get_output_port(0), device.GetInputPort("cable_forces"))
        return total

    def displayed_forces(self, channel_sum: Optional[Adder] = None) -> OutputPort:
        """The output port of the cable tensions the device displays [N] (3N)."""
        if not self.simulated:
            return self.haptoct_device.GetOutputPort("displayed_forces")
        if channel_sum is not None:
            return channel_sum.get_output_port(0)
        return self.impedance.GetOutputPort("cable_forces")


def AddHaptOctDevice(
    builder: DiagramBuilder, config: "TeleopConfig"
) -> tuple[HaptOctDevice, Operator]:
    """Add the simulated HaptOct and the operator's hand holding it (``config.intent``),
    connected to each other; returns (device, operator). The device's ``cable_forces`` input is
    left open."""
    device = builder.AddNamedSystem(
        "haptoct_device",
        HaptOctDevice(
            dynamics=config.device,
            rate=config.haptic_rate,
            initial=config.intent(0.0)[0],
            quantize_encoder=config.quantize_encoder,
        ),
    )
    intent = config.channel.operator_intent(config.intent, config)
    operator = builder.AddNamedSystem(
        "operator", Operator(intent, HAPTOCT.num_sections, config.operator)
    )
    builder.Connect(
        device.GetOutputPort("configuration"), operator.GetInputPort("device_configuration")
    )
    builder.Connect(device.GetOutputPort("velocity"), operator.GetInputPort("device_velocity"))
    builder.Connect(operator.GetOutputPort("force"), device.GetInputPort("operator_force"))
    return device, operator


def AddHaptOctMaster(
    builder: DiagramBuilder, config: "TeleopConfig", device: Optional[LeafSystem] = None
) -> HaptOctMaster:
    """Add the HaptOct side: the operator's hand, the device, the impedance display
    (eq. 2.4-2.10) and the master kinematics scaled to the slave (2.2.7). With ``device``, a
    real HaptOct's driver (``hardware.HaptOctSerial``, not yet added), the person, the device
    and the impedance are real and only the driver and the kinematics are added. Returns
    ``HaptOctMaster``."""
    kinematics = builder.AddNamedSystem(
        "master_kinematics", MasterKinematics(default_scaling(config.robot.sections()))
    )
    if device is not None:
        builder.AddNamedSystem("haptoct_device", device)
        builder.Connect(
            device.GetOutputPort("cable_lengths"), kinematics.GetInputPort("cable_lengths")
        )
        return HaptOctMaster(device, None, None, kinematics)
    device, operator = AddHaptOctDevice(builder, config)
    impedance = builder.AddNamedSystem(
        "impedance", HaptOctImpedance(config.impedance, rate=config.haptic_rate)
    )
    builder.Connect(device.GetOutputPort("cable_lengths"), impedance.GetInputPort("cable_lengths"))
    builder.Connect(device.GetOutputPort("cable_lengths"), kinematics.GetInputPort("cable_lengths"))
    return HaptOctMaster(device, operator, impedance, kinematics)


__all__ = ["AddHaptOctDevice", "AddHaptOctMaster", "HaptOctMaster"]
