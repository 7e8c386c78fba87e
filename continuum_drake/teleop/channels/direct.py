"""The direct channel (2.2.6): the master's command forward over one ``NetworkLink``, the slave's
error back over the other, scaled to master cable lengths for the impedance display."""

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from continuum_drake.haptoct import default_scaling, error_to_master_matrix
from continuum_drake.network import NetworkLink
from continuum_drake.params import HAPTOCT
from continuum_drake.teleop.channels.base import ChannelConfigBase
from continuum_drake.teleop.haptoct_master import HaptOctMaster
from continuum_drake.teleop.octarm_slave import OctArmSlave, rest_command

if TYPE_CHECKING:
    from continuum_drake.teleop.config import TeleopConfig


@dataclass(frozen=True)
class DirectChannel:
    """Handles of ``AddDirectChannel``: position forward, error back (2.2.6)."""

    link_master_to_slave: NetworkLink
    link_slave_to_master: NetworkLink
    error_to_master: MatrixGain
    slave_command: OutputPort
    """The command that reaches the slave controller (3N)."""
    ports: dict[str, OutputPort]
    """The channel's ports ``MakeTeleoperation`` exports: ``cable_forces`` (3N [N], what the
    device displays) and ``felt_slave_error`` (3N [m], the slave error in master cable lengths
    the impedance displays)."""


def AddDirectChannel(
    builder: DiagramBuilder,
    master: HaptOctMaster,
    slave: Optional[OctArmSlave],
    config: "TeleopConfig",
) -> DirectChannel:
    """Join ``master`` and ``slave`` (None: a slave at rest, zero error) by two
    ``NetworkLink``s: the master's command forward, the slave's error back, scaled to master
    cable lengths (``error_to_master_matrix``); the device displays the impedance's forces.
    Returns ``DirectChannel``."""
    sections = config.robot.sections() if slave is None else slave.model.sections
    n = 3 * HAPTOCT.num_sections
    forward = builder.AddNamedSystem(
        "link_master_to_slave",
        NetworkLink(n, config.master_to_slave, initial=rest_command(sections)),
    )
    back = builder.AddNamedSystem("link_slave_to_master", NetworkLink(n, config.slave_to_master))
    to_master = builder.AddNamedSystem("error_to_master", MatrixGain(error_to_master(sections)))
    builder.Connect(
        master.master_kinematics.GetOutputPort("command"), forward.GetInputPort("input")
    )
    builder.Connect(back.GetOutputPort("output"), to_master.get_input_port(0))
    builder.Connect(to_master.get_output_port(0), master.slave_error_input())
    master.display_forces(builder)
    if slave is not None:
        builder.Connect(
            forward.GetOutputPort("output"), slave.slave_controller.GetInputPort("command")
        )
        builder.Connect(
            forward.GetOutputPort("age"), slave.slave_controller.GetInputPort("command_age")
        )
        builder.Connect(slave.slave_controller.GetOutputPort("error"), back.GetInputPort("input"))
    else:
        zero = builder.AddNamedSystem("no_slave", ConstantVectorSource(np.zeros(n)))
        builder.Connect(zero.get_output_port(0), back.GetInputPort("input"))
    ports = {
        "cable_forces": master.displayed_forces(),
        "felt_slave_error": to_master.get_output_port(0),
    }
    return DirectChannel(forward, back, to_master, forward.GetOutputPort("output"), ports)


def error_to_master(sections: tuple) -> np.ndarray:
    """The matrix (3N x 3N) from the slave's tendon-length errors [m] to master cable lengths
    [m]."""
    return error_to_master_matrix(default_scaling(sections), sections)


@dataclass
class DirectChannelConfig(ChannelConfigBase):
    """The direct channel (2.2.6): position forward, error force back. It has no parameters of
    its own: its links are ``TeleopConfig.master_to_slave`` and ``slave_to_master``."""

    name: ClassVar[str] = "direct"
    renders_locally: ClassVar[bool] = False
    """False: the master feels the slave's error a round trip after the command that caused it."""
    runs_distributed: ClassVar[bool] = True
    """True: ``continuum_drake.distributed`` runs it across two processes."""

    def add(
        self,
        builder: DiagramBuilder,
        master: HaptOctMaster,
        slave: Optional[OctArmSlave],
        config: "TeleopConfig",
    ) -> DirectChannel:
        """``AddDirectChannel``."""
        return AddDirectChannel(builder, master, slave, config)

    def add_slave_half(
        self,
        builder: DiagramBuilder,
        slave: OctArmSlave,
        config: "TeleopConfig",
        command: OutputPort,
    ) -> None:
        """The slave program's part beyond the controller's error: nothing (no model is sent)."""
        return None

    def add_master_half(
        self,
        builder: DiagramBuilder,
        master: HaptOctMaster,
        config: "TeleopConfig",
        error: OutputPort,
        model: OutputPort,
        fade: Callable[[OutputPort], OutputPort],
    ) -> None:
        """The master program's part: the received ``error`` (in master cable lengths) into the
        impedance, whose forces the device shows through ``fade`` (the feedback watchdog). A real
        HaptOct renders the error on board: ``fade`` then fades the error it is sent."""
        if master.simulated:
            builder.Connect(error, master.impedance.GetInputPort("slave_error"))
            builder.Connect(
                fade(master.impedance.GetOutputPort("cable_forces")),
                master.haptoct_device.GetInputPort("cable_forces"),
            )
        else:
            builder.Connect(fade(error), master.slave_error_input())
            master.display_forces(builder)
        return None


__all__ = ["AddDirectChannel", "DirectChannel", "DirectChannelConfig", "error_to_master"]
