"""Builders of the two programs of a distributed teleoperation: ``AddMasterLcmChannel`` joins a
``HaptOctMaster`` to the network, ``AddSlaveLcmChannel`` an ``OctArmSlave``. Each side then
has the ports a channel would have connected, so the same ``AddHaptOctMaster`` and
``AddOctArmSlave`` build either the in-process loop or the two programs. The channel's own part
of each program is built by ``config.channel`` (``add_master_half``, ``add_slave_half``): the
model-mediated channel runs the environment estimator on the slave and renders its model on the
master; the direct channel displays the slave's error.
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.lcm import DrakeLcmInterface
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from continuum_drake.distributed.protocol import COMMAND, FEEDBACK
from continuum_drake.distributed.systems import (
    FeedbackWatchdog,
    MessageEncoder,
    MessageReceiver,
    wall_clock,
)
from continuum_drake.kinematics import block_tendon_jacobian
from continuum_drake.network.model_mediated import MODEL_SIZE
from continuum_drake.teleop import (
    EnvironmentEstimation,
    HaptOctMaster,
    ModelRendering,
    OctArmSlave,
    TeleopConfig,
)
from continuum_drake.teleop.channels.direct import error_to_master
from continuum_drake.teleop.octarm_slave import rest_command

DEFAULT_POLL_RATE = 1000.0
"""Rate at which a receiver checks its inbox and delivers due messages [Hz]."""

LEAD_BEYOND_MARGIN = 0.5
"""How far beyond the watchdog's margin a peer's clock may lead before its messages are rejected
as "future" [s]: a skew just beyond the margin is still measured, and refused by name
(``experiments.distributed.ClockSkew``)."""


def max_clock_lead(config: TeleopConfig) -> float:
    """The receivers' ``max_lead`` [s]: the watchdog's margin plus ``LEAD_BEYOND_MARGIN``."""
    return config.slave_controller.watchdog_margin + LEAD_BEYOND_MARGIN


@dataclass(frozen=True)
class MasterLcmChannel:
    """Handles of ``AddMasterLcmChannel``."""

    command_encoder: MessageEncoder
    command_publisher: LcmPublisherSystem
    feedback_receiver: MessageReceiver
    error_to_master: MatrixGain
    feedback_watchdog: FeedbackWatchdog
    model_rendering: Optional[ModelRendering] = None
    """The model renderer and its wiring (what the model-mediated channel's ``add_master_half``
    returns; None for the direct channel)."""


@dataclass(frozen=True)
class SlaveLcmChannel:
    """Handles of ``AddSlaveLcmChannel`` (``no_contact`` None when the slave has a surface)."""

    command_receiver: MessageReceiver
    feedback_encoder: MessageEncoder
    feedback_publisher: LcmPublisherSystem
    no_contact: object
    environment_estimation: Optional[EnvironmentEstimation] = None
    """The environment estimator and its wiring (what the model-mediated channel's
    ``add_slave_half`` returns); without it a "no_model" source sends zeros."""


def AddMasterLcmChannel(
    builder: DiagramBuilder,
    master: HaptOctMaster,
    lcm: DrakeLcmInterface,
    config: TeleopConfig,
    session_id: int,
    key: Optional[bytes] = None,
    feedback_timeout: Optional[float] = None,
    fade_time: float = 0.5,
    poll_rate: float = DEFAULT_POLL_RATE,
    clock: Callable[[], float] = wall_clock,
) -> MasterLcmChannel:
    """Connect ``master`` (``AddHaptOctMaster``) to the network ``lcm`` (a ``DrakeLcm``): the
    master's command is published on TELEOP_COMMAND every ``config.master_to_slave.period``;
    TELEOP_FEEDBACK is received through the emulated ``config.slave_to_master`` link, its error
    scaled to master cable lengths into the impedance display, whose forces the device shows through
    a ``FeedbackWatchdog``: feedback older than ``feedback_timeout`` [s] (default
    ``config.slave_to_master.watchdog_timeout(config.slave_controller.watchdog_margin)``) fades the
    forces to zero in ``fade_time`` [s], and fresh feedback fades them back in as fast. With a real
    HaptOct (``hardware.HaptOctSerial``), whose impedance runs on board, the watchdog fades the
    slave error sent to it instead. Send and receive times are on ``clock``; each command echoes
    the newest accepted feedback (the clock offset's round trips). Returns ``MasterLcmChannel``."""
    sections = config.robot.sections()
    if feedback_timeout is None:
        feedback_timeout = config.slave_to_master.watchdog_timeout(
            config.slave_controller.watchdog_margin
        )
    publisher = builder.AddNamedSystem(
        "command_publisher",
        LcmPublisherSystem.Make(
            channel=COMMAND.channel,
            lcm_type=COMMAND.lcm_type,
            lcm=lcm,
            publish_period=config.master_to_slave.period,
        ),
    )
    receiver = builder.AddNamedSystem(
        "feedback_receiver",
        MessageReceiver(
            FEEDBACK,
            lcm,
            session_id,
            key,
            link=config.slave_to_master,
            poll_rate=poll_rate,
            initial={"configuration": rest_command(sections)},
            max_lead=max_clock_lead(config),
            clock=clock,
        ),
    )
    encoder = builder.AddNamedSystem(
        "command_encoder", MessageEncoder(COMMAND, session_id, key, clock, receiver)
    )
    to_master = builder.AddNamedSystem("error_to_master", MatrixGain(error_to_master(sections)))
    watchdog = builder.AddNamedSystem(
        "feedback_watchdog", FeedbackWatchdog(9, feedback_timeout, poll_rate, fade_time)
    )
    builder.Connect(
        master.master_kinematics.GetOutputPort("command"), encoder.GetInputPort("command")
    )
    builder.Connect(encoder.GetOutputPort("message"), publisher.get_input_port())
    builder.Connect(receiver.GetOutputPort("error"), to_master.get_input_port(0))
    builder.Connect(receiver.GetOutputPort("age"), watchdog.GetInputPort("feedback_age"))

    def faded(forces: OutputPort) -> OutputPort:
        builder.Connect(forces, watchdog.GetInputPort("cable_forces"))
        return watchdog.GetOutputPort("cable_forces")

    rendering = config.channel.add_master_half(
        builder,
        master,
        config,
        to_master.get_output_port(0),
        receiver.GetOutputPort("model"),
        faded,
    )
    return MasterLcmChannel(encoder, publisher, receiver, to_master, watchdog, rendering)


def _slave_configuration(builder: DiagramBuilder, slave: OctArmSlave) -> OutputPort:
    """The section configuration (U, V, s per section) the slave reports: the simulated arm's,
    the state estimator's, or a real arm's from its muscle lengths (Table 2.1: J^-1 l)."""
    if slave.octarm is not None or slave.sensing is not None:
        return slave.section_bends()
    J = block_tendon_jacobian([section.d for section in slave.model.sections])
    mapping = builder.AddNamedSystem("measured_configuration", MatrixGain(np.linalg.inv(J)))
    builder.Connect(slave.tendon_lengths(), mapping.get_input_port(0))
    return mapping.get_output_port(0)


def AddSlaveLcmChannel(
    builder: DiagramBuilder,
    slave: OctArmSlave,
    lcm: DrakeLcmInterface,
    config: TeleopConfig,
    session_id: int,
    key: Optional[bytes] = None,
    poll_rate: float = DEFAULT_POLL_RATE,
    clock: Callable[[], float] = wall_clock,
) -> SlaveLcmChannel:
    """Connect ``slave`` (``AddOctArmSlave``) to the network ``lcm``: TELEOP_COMMAND is received
    through the emulated ``config.master_to_slave`` link into the slave controller (command and
    its age: the controller's watchdog holds, then rests, on stale commands); the controller's
    error, the measured section coordinates, the contact force and the watchdog flag are
    published on TELEOP_FEEDBACK every ``config.slave_to_master.period``, each echoing the newest
    accepted command; times are on ``clock``. Returns ``SlaveLcmChannel``."""
    receiver = builder.AddNamedSystem(
        "command_receiver",
        MessageReceiver(
            COMMAND,
            lcm,
            session_id,
            key,
            link=config.master_to_slave,
            poll_rate=poll_rate,
            initial={"command": rest_command(slave.model)},
            max_lead=max_clock_lead(config),
            clock=clock,
        ),
    )
    encoder = builder.AddNamedSystem(
        "feedback_encoder", MessageEncoder(FEEDBACK, session_id, key, clock, receiver)
    )
    publisher = builder.AddNamedSystem(
        "feedback_publisher",
        LcmPublisherSystem.Make(
            channel=FEEDBACK.channel,
            lcm_type=FEEDBACK.lcm_type,
            lcm=lcm,
            publish_period=config.slave_to_master.period,
        ),
    )
    controller = slave.slave_controller
    builder.Connect(receiver.GetOutputPort("command"), controller.GetInputPort("command"))
    builder.Connect(receiver.GetOutputPort("age"), controller.GetInputPort("command_age"))
    builder.Connect(controller.GetOutputPort("error"), encoder.GetInputPort("error"))
    builder.Connect(_slave_configuration(builder, slave), encoder.GetInputPort("configuration"))
    builder.Connect(controller.GetOutputPort("watchdog"), encoder.GetInputPort("watchdog"))
    no_contact = None
    if slave.surface is not None:
        builder.Connect(
            slave.surface.GetOutputPort("contact_force"), encoder.GetInputPort("contact_force")
        )
    else:
        no_contact = builder.AddNamedSystem("no_contact", ConstantVectorSource([0.0]))
        builder.Connect(no_contact.get_output_port(0), encoder.GetInputPort("contact_force"))
    estimation = config.channel.add_slave_half(
        builder, slave, config, receiver.GetOutputPort("command")
    )
    if estimation is not None:
        builder.Connect(estimation.model_message.get_output_port(0), encoder.GetInputPort("model"))
    else:
        no_model = builder.AddNamedSystem(
            "no_model", ConstantVectorSource(np.zeros(MODEL_SIZE + 2))
        )
        builder.Connect(no_model.get_output_port(0), encoder.GetInputPort("model"))
    builder.Connect(encoder.GetOutputPort("message"), publisher.get_input_port())
    return SlaveLcmChannel(receiver, encoder, publisher, no_contact, estimation)
