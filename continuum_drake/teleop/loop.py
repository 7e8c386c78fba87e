"""The whole Fig. 2.7 loop, in the style of RussTedrake/manipulation's ``MakeHardwareStation``:
``AddTeleoperation`` adds the master (``AddHaptOctMaster``), the slave (``AddOctArmSlave``) and
the channel ``config.channel`` builds to a caller's ``DiagramBuilder``; ``MakeTeleoperation``
builds the loop as a ``Diagram`` with exported, named ports.

Each ``Add...`` returns a frozen dataclass of handles whose field names equal the names of the
systems it added (``master.impedance`` is the system named "impedance").
"""

from dataclasses import dataclass
from typing import Optional, Union

from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, OutputPort

from continuum_drake.teleop.channels import DirectChannel, ModelMediatedChannel, WaveChannel
from continuum_drake.teleop.config import TeleopConfig
from continuum_drake.teleop.haptoct_master import AddHaptOctMaster, HaptOctMaster
from continuum_drake.teleop.octarm_slave import AddOctArmSlave, OctArmSlave
from continuum_drake.teleop.tendril_slave import AddTendrilTeleopSlave, TendrilTeleopSlave
from continuum_drake.validation import validate_config

MASTER_PORTS = (
    "cable_forces",
    "master_configuration",
    "master_velocity",
    "master_cable_lengths",
    "hand_force",
    "master_command",
    "felt_slave_error",
)
"""Ports ``MakeTeleoperation`` always exports (see its docstring)."""

SLAVE_PORTS = (
    "slave_command",
    "slave_state",
    "slave_section_bends",
    "slave_tendon_lengths",
    "pressures",
    "watchdog",
)
"""Ports ``MakeTeleoperation`` exports when ``config.with_slave``."""


@dataclass(frozen=True)
class Teleoperation:
    """Handles of ``AddTeleoperation``: the two sides, the channel, and ``ports``, the named
    output ports ``MakeTeleoperation`` exports (name -> OutputPort)."""

    master: HaptOctMaster
    slave: Optional[Union[OctArmSlave, TendrilTeleopSlave]]
    channel: Union[DirectChannel, WaveChannel, ModelMediatedChannel]
    ports: dict[str, OutputPort]


def AddTeleoperation(
    builder: DiagramBuilder,
    config: TeleopConfig,
    master_device: Optional[LeafSystem] = None,
    slave_valves: Optional[LeafSystem] = None,
) -> Teleoperation:
    """Add the whole Fig. 2.7 loop of ``config`` (validated here) to ``builder``: the master, the
    slave (with ``config.with_slave``) and the channel ``config.channel`` builds. Returns
    ``Teleoperation``; its ``ports`` are those ``MakeTeleoperation`` exports. Loggers added to
    the same builder run faster than on a nested ``MakeTeleoperation`` Diagram (Drake does extra
    work to dispatch the 2.5 kHz events of a nested diagram). ``master_device`` and
    ``slave_valves`` (drivers of ``continuum_drake.hardware``) put real devices in the loop
    (see ``AddHaptOctMaster``, ``AddOctArmSlave``); then the ports that only a simulation has
    (``hand_force``, the slave's state and contact force) are not exported, and
    ``master_link_status`` / ``slave_link_status`` are."""
    config = validate_config(config)
    master = AddHaptOctMaster(builder, config, master_device)
    slave = None
    if config.with_slave and config.slave == "tendril":
        if slave_valves is not None:
            raise ValueError(
                "slave_valves drive an OctArm's regulators: the 'tendril' slave has none"
            )
        slave = AddTendrilTeleopSlave(builder, config)
    elif config.with_slave:
        slave = AddOctArmSlave(builder, config, slave_valves)
    channel = config.channel.add(builder, master, slave, config)
    device = master.haptoct_device
    ports = dict(channel.ports)
    ports["master_configuration"] = device.GetOutputPort("configuration")
    ports["master_velocity"] = device.GetOutputPort("velocity")
    ports["master_cable_lengths"] = device.GetOutputPort("cable_lengths")
    if master.operator is not None:
        ports["hand_force"] = master.operator.GetOutputPort("force")
    else:
        ports["master_link_status"] = device.GetOutputPort("link_status")
    ports["master_command"] = master.master_kinematics.GetOutputPort("command")
    if slave is not None:
        ports["slave_command"] = channel.slave_command
        ports.update(slave.ports())
    return Teleoperation(master, slave, channel, ports)


def MakeTeleoperation(config: Optional[TeleopConfig] = None) -> Diagram:
    """The Fig. 2.7 loop of ``config`` (a ``TeleopConfig``, validated here) as a Diagram named
    "teleoperation" with exported output ports:

    * ``cable_forces`` (3N [N]): the tensions the device displays;
    * ``master_configuration``, ``master_velocity`` (3N: u, v [rad], s [m] per section and
      rates); ``master_cable_lengths`` (3N [m], the encoder reading);
    * ``hand_force`` (3N [N m, N m, N]): the interaction force of the operator's hand;
    * ``master_command`` (3N): the master's scaled command before the channel;
    * ``felt_slave_error``: direct channel: the slave error in master cable lengths [m] the
      impedance displays; wave channel: the wave force on the master [N];
    * with the slave: ``slave_command`` (3N, what reaches the slave controller),
      ``slave_state`` (the plant's [q, qd]), ``slave_section_bends`` (3N), ``slave_tendon_lengths``
      (3N [m]), ``pressures`` (3N saturated muscle pressures [Pa]), ``watchdog`` (1);
    * with a surface: ``contact_force`` (1 [N]) and ``slave_contact_forces`` (nq, its
      generalized force: ground truth, for comparison); with ``sensing: estimated``:
      ``estimated_state`` ([q, qd]) and ``estimated_contact_forces`` (nq); wave channel:
      ``observed_energy`` (1 [J]);
      model-mediated channel: ``environment_model`` (the slave's estimate, ``MODEL_FIELDS``) and
      ``rendered_model`` (the master's rendering: weight, normal, offset), and
      ``felt_slave_error`` is the rendered cable forces [N].

    Add loggers, visualisers or other systems to it by adding the Diagram to your own builder
    (or, for the fastest runs, call ``AddTeleoperation`` on your builder).
    """
    builder = DiagramBuilder()
    loop = AddTeleoperation(builder, TeleopConfig() if config is None else config)
    for name, port in loop.ports.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("teleoperation")
    return diagram


__all__ = ["MASTER_PORTS", "SLAVE_PORTS", "AddTeleoperation", "MakeTeleoperation", "Teleoperation"]
