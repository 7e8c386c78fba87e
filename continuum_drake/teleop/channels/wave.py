"""The wave-variable channel: a wave link per cable (``network.WaveVariableLink``) with a
passivity controller, over the two links; the slave follows the wave command."""

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort
from pydrake.systems.primitives import Adder, AffineSystem, ConstantVectorSource, MatrixGain

from continuum_drake.haptoct import default_scaling
from continuum_drake.kinematics import block_tendon_jacobian, tendon_lengths
from continuum_drake.network import WaveParams, WaveVariableLink
from continuum_drake.params import HAPTOCT
from continuum_drake.teleop.channels.base import ChannelConfigBase
from continuum_drake.teleop.haptoct_master import HaptOctMaster
from continuum_drake.teleop.octarm_slave import OctArmSlave
from continuum_drake.validation import require_fields, require_instance, require_positive

if TYPE_CHECKING:
    from continuum_drake.teleop.config import Intent, TeleopConfig


@dataclass(frozen=True)
class WaveChannel:
    """Handles of ``AddWaveChannel``."""

    wave_variable_link: LeafSystem
    cable_velocity: MatrixGain
    wave_command: AffineSystem
    slave_position: AffineSystem
    no_error: ConstantVectorSource
    cable_force_sum: Adder
    slave_command: OutputPort
    """The command that reaches the slave controller (3N)."""
    ports: dict[str, OutputPort]
    """The channel's ports ``MakeTeleoperation`` exports: ``cable_forces`` (3N [N]),
    ``felt_slave_error`` (the wave force on the master [N]) and ``observed_energy`` (1 [J])."""


def _affine(matrix: np.ndarray, offset: np.ndarray) -> AffineSystem:
    """y = matrix u + offset as a stateless AffineSystem."""
    rows, columns = matrix.shape
    return AffineSystem(
        np.zeros((0, 0)), np.zeros((0, columns)), np.zeros(0), np.zeros((rows, 0)), matrix, offset
    )


def AddWaveChannel(
    builder: DiagramBuilder,
    master: HaptOctMaster,
    slave: Optional[OctArmSlave],
    config: "TeleopConfig",
) -> WaveChannel:
    """Join ``master`` and ``slave`` (None: a slave at rest) by a wave-variable channel per
    cable (``network.WaveVariableLink``, ``config.channel.wave``) over the two links. The slave
    follows the wave command through the master kinematics' affine scaling; the device displays
    the impedance's local terms (max length, bounds) plus the wave force. Returns
    ``WaveChannel``."""
    channel = config.channel
    sections = config.robot.sections() if slave is None else slave.model.sections
    device, n = master.haptoct_device, 3 * HAPTOCT.num_sections
    J_m = device.cable_jacobian
    wave = builder.AddNamedSystem(
        "wave_variable_link",
        WaveVariableLink(
            n,
            channel.wave,
            config.master_to_slave,
            config.slave_to_master,
            device.cable_lengths(config.intent(0.0)[0]),
            config.haptic_rate,
            channel.pretension,
            config.impedance.force_limit,
            config.impedance.C_e,
        ),
    )
    velocity = builder.AddNamedSystem("cable_velocity", MatrixGain(J_m))
    builder.Connect(device.GetOutputPort("velocity"), velocity.get_input_port(0))
    builder.Connect(velocity.get_output_port(0), wave.GetInputPort("master_velocity"))
    builder.Connect(device.GetOutputPort("cable_lengths"), wave.GetInputPort("master_position"))
    # Wave command (cable lengths in master units) -> slave section coordinates (Table 2.1 is
    # linear).
    G, g0 = default_scaling(sections).matrices()
    command = builder.AddNamedSystem("wave_command", _affine(G @ np.linalg.inv(J_m), g0))
    builder.Connect(wave.GetOutputPort("command"), command.get_input_port(0))
    # The slave's cable lengths in master units: x_s = J_m G^-1 (J_s^-1 l_s - g0).
    J_s = block_tendon_jacobian([sec.d for sec in sections])
    back = J_m @ np.linalg.inv(G)
    position = builder.AddNamedSystem(
        "slave_position", _affine(back @ np.linalg.inv(J_s), -back @ g0)
    )
    builder.Connect(position.get_output_port(0), wave.GetInputPort("slave_position"))
    no_error = builder.AddNamedSystem("no_error", ConstantVectorSource(np.zeros(n)))
    builder.Connect(no_error.get_output_port(0), master.slave_error_input())
    total = master.display_forces(builder, wave.GetOutputPort("master_force"))
    if slave is not None:
        builder.Connect(command.get_output_port(0), slave.slave_controller.GetInputPort("command"))
        builder.Connect(
            wave.GetOutputPort("command_age"), slave.slave_controller.GetInputPort("command_age")
        )
        builder.Connect(slave.tendon_lengths(), position.get_input_port(0))
    else:
        still = builder.AddNamedSystem(
            "no_slave",
            ConstantVectorSource(
                np.concatenate([tendon_lengths(0.0, 0.0, sec.length, sec.d) for sec in sections])
            ),
        )
        builder.Connect(still.get_output_port(0), position.get_input_port(0))
    ports = {
        "cable_forces": master.displayed_forces(total),
        "felt_slave_error": wave.GetOutputPort("master_force"),
        "observed_energy": wave.GetOutputPort("observed_energy"),
    }
    return WaveChannel(
        wave, velocity, command, position, no_error, total, command.get_output_port(0), ports
    )


@dataclass
class WaveChannelConfig(ChannelConfigBase):
    """The wave-variable channel: wave variables per cable with a passivity controller."""

    name: ClassVar[str] = "wave"
    renders_locally: ClassVar[bool] = False
    """False: the master feels the slave a round trip after the command that caused it."""
    runs_distributed: ClassVar[bool] = False
    """False: it runs in one process only (its wave links are simulated)."""
    wave: WaveParams = field(default_factory=WaveParams)
    """The wave links' impedance and passivity controller."""
    pretension: float = 3.0
    """Cable pretension of the wave scheme [N] (keeps its bilateral forces inside [0, limit])."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_instance("channel.wave", self.wave, WaveParams)
        require_positive("channel.pretension", self.pretension)

    def felt_force_offset(self) -> float:
        """The constant cable tension [N] the device displays beyond the felt force: the
        pretension."""
        return self.pretension

    def operator_intent(self, intent: "Intent", config: "TeleopConfig") -> "Intent":
        """What the operator's hand does on this channel: ``intent``, also balancing the constant
        cable pretension (3 cables per section) with the hand's axial stiffness."""
        offset = np.tile(
            [0.0, 0.0, 3 * self.pretension / config.operator.axial_stiffness], HAPTOCT.num_sections
        )

        def pretensioned(t: float, base: "Intent" = intent) -> tuple[np.ndarray, np.ndarray]:
            q, qd = base(t)
            return q + offset, qd

        return pretensioned

    def add(
        self,
        builder: DiagramBuilder,
        master: HaptOctMaster,
        slave: Optional[OctArmSlave],
        config: "TeleopConfig",
    ) -> WaveChannel:
        """``AddWaveChannel``."""
        return AddWaveChannel(builder, master, slave, config)

    def add_slave_half(
        self,
        builder: DiagramBuilder,
        slave: OctArmSlave,
        config: "TeleopConfig",
        command: OutputPort,
    ) -> None:
        """Refused: see ``runs_distributed``."""
        raise ValueError(NOT_DISTRIBUTED)

    def add_master_half(
        self,
        builder: DiagramBuilder,
        master: HaptOctMaster,
        config: "TeleopConfig",
        error: OutputPort,
        model: OutputPort,
        fade: Callable[[OutputPort], OutputPort],
    ) -> None:
        """Refused: see ``runs_distributed``."""
        raise ValueError(NOT_DISTRIBUTED)


NOT_DISTRIBUTED = (
    "channel: the wave channel runs in one process only (its wave links are simulated); use "
    "DirectChannelConfig or ModelMediatedChannelConfig across processes"
)


__all__ = ["AddWaveChannel", "WaveChannel", "WaveChannelConfig"]
