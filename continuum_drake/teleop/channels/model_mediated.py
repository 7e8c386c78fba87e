"""Model-mediated teleoperation (``network.model_mediated``): the master's command forward over
one ``NetworkLink``; back over the other, the slave's estimate of what it touches
(``AddEnvironmentEstimation``), which the master renders locally (``AddModelRendering``)."""

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, ClassVar, Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    MatrixGain,
    Multiplexer,
)

from continuum_drake.network import (
    EnvironmentEstimator,
    EstimatorParams,
    ModelRenderer,
    NetworkLink,
    RendererParams,
)
from continuum_drake.network.model_mediated import MODEL_SIZE
from continuum_drake.network.proximal_model import (
    PROXIMAL_SIZE,
    ProximalComplianceEstimator,
    ProximalModelParams,
    ProximalPrediction,
)
from continuum_drake.params import HAPTOCT
from continuum_drake.teleop.channels.base import ChannelConfigBase
from continuum_drake.teleop.channels.direct import error_to_master
from continuum_drake.teleop.haptoct_master import HaptOctMaster
from continuum_drake.teleop.octarm_slave import OctArmSlave, rest_command, slave_model
from continuum_drake.validation import require_fields, require_instance

if TYPE_CHECKING:
    from continuum_drake.teleop.config import TeleopConfig


@dataclass(frozen=True)
class ModelMediatedChannel:
    """Handles of ``AddModelMediatedChannel``."""

    link_master_to_slave: NetworkLink
    link_slave_to_master: NetworkLink
    environment_estimator: EnvironmentEstimator
    slave_error_inputs: Multiplexer
    slave_error: MatrixGain
    model_message: Multiplexer
    model_unpack: Demultiplexer
    model_renderer: ModelRenderer
    no_error: ConstantVectorSource
    cable_force_sum: Optional[Adder]
    slave_command: OutputPort
    """The command that reaches the slave controller (3N)."""
    ports: dict[str, OutputPort]
    """The channel's ports ``MakeTeleoperation`` exports: ``cable_forces`` (3N [N]),
    ``felt_slave_error`` (the rendered cable forces [N]), ``environment_model`` (the slave's
    estimate, ``MODEL_FIELDS``) and ``rendered_model`` (the master's rendering)."""


@dataclass(frozen=True)
class EnvironmentEstimation:
    """Handles of ``AddEnvironmentEstimation``."""

    environment_estimator: EnvironmentEstimator
    slave_error_inputs: Multiplexer
    slave_error: MatrixGain
    model_message: Multiplexer
    proximal_estimator: Optional[ProximalComplianceEstimator] = None


def proximal_model_params(config: "TeleopConfig") -> Optional[ProximalModelParams]:
    """``config.channel.proximal_model`` (None: no proximal model, or another channel)."""
    return getattr(config.channel, "proximal_model", None)


def message_sizes(config: "TeleopConfig") -> list[int]:
    """The model message's parts: ``MODEL_FIELDS``, the section's 2 errors and, with
    ``channel.proximal_model``, ``PROXIMAL_FIELDS``."""
    extra = [PROXIMAL_SIZE] if proximal_model_params(config) is not None else []
    return [MODEL_SIZE, 2] + extra


def AddEnvironmentEstimation(
    builder: DiagramBuilder,
    slave: Optional[OctArmSlave],
    config: "TeleopConfig",
    command: OutputPort,
) -> EnvironmentEstimation:
    """The slave's half of model-mediated teleoperation: an ``EnvironmentEstimator`` fed by
    ``command`` (the output port of the command the slave received, 3N) and the slave's
    generalized contact forces (``OctArmSlave.contact_forces``: the surface's, or the contact
    estimator's with ``sensing: estimated``), and the section's command minus reached (U, V);
    ``model_message`` outputs both as one vector (``MODEL_FIELDS`` then the 2 errors). With
    ``slave`` None (a slave at rest) there is no contact and no error. Returns
    ``EnvironmentEstimation``."""
    if slave is not None and slave.octarm is None and slave.sensing is None:
        raise ValueError(
            "the model-mediated channel needs the slave's section bends and contact forces, "
            "which a real OctArm's regulators (OctArmValves) do not measure: use sensing: "
            "estimated, or channel 'direct' or 'wave'"
        )
    model = slave_model(config) if slave is None else slave.model
    params = config.channel.environment_estimator
    if slave is not None and slave.sensing is not None:
        params = replace(params, force_threshold=params.estimated_force_threshold)
    n = 3 * model.num_sections
    section = params.section
    estimator = builder.AddNamedSystem("environment_estimator", EnvironmentEstimator(model, params))
    # The section's command minus reached (U, V), from [command (3N), section bends (3N)].
    difference = np.zeros((2, 2 * n))
    difference[0, 3 * section], difference[1, 3 * section + 1] = 1.0, 1.0
    difference[0, n + 3 * section], difference[1, n + 3 * section + 1] = -1.0, -1.0
    error_inputs = builder.AddNamedSystem("slave_error_inputs", Multiplexer([n, n]))
    error_bends = builder.AddNamedSystem("slave_error", MatrixGain(difference))
    message = builder.AddNamedSystem("model_message", Multiplexer(message_sizes(config)))
    builder.Connect(error_inputs.get_output_port(0), error_bends.get_input_port(0))
    builder.Connect(estimator.GetOutputPort("model"), message.get_input_port(0))
    builder.Connect(error_bends.get_output_port(0), message.get_input_port(1))
    builder.Connect(command, estimator.GetInputPort("command"))
    builder.Connect(command, error_inputs.get_input_port(0))
    if slave is not None:
        builder.Connect(slave.section_bends(), error_inputs.get_input_port(1))
    else:
        builder.Connect(command, error_inputs.get_input_port(1))
    contact = None if slave is None else slave.contact_forces()
    if contact is None:
        free = builder.AddNamedSystem("no_contact", ConstantVectorSource(np.zeros(model.nq)))
        contact = free.get_output_port(0)
    builder.Connect(contact, estimator.GetInputPort("contact_forces"))
    proximal, proximal_params = None, proximal_model_params(config)
    if proximal_params is not None:
        proximal = builder.AddNamedSystem(
            "proximal_estimator", ProximalComplianceEstimator(model, proximal_params)
        )
        builder.Connect(contact, proximal.GetInputPort("contact_forces"))
        if slave is not None:
            slave_error = slave.slave_controller.GetOutputPort("error")
        else:
            slave_error = builder.AddNamedSystem(
                "no_slave_error", ConstantVectorSource(np.zeros(n))
            ).get_output_port(0)
        builder.Connect(slave_error, proximal.GetInputPort("slave_error"))
        builder.Connect(proximal.GetOutputPort("proximal_model"), message.get_input_port(2))
    return EnvironmentEstimation(estimator, error_inputs, error_bends, message, proximal)


@dataclass(frozen=True)
class ModelRendering:
    """Handles of ``AddModelRendering`` (``cable_force_sum`` None on a real HaptOct)."""

    model_unpack: Demultiplexer
    model_renderer: ModelRenderer
    no_error: Optional[ConstantVectorSource]
    cable_force_sum: Optional[Adder]
    proximal_prediction: Optional[ProximalPrediction] = None


def AddModelRendering(
    builder: DiagramBuilder,
    master: HaptOctMaster,
    config: "TeleopConfig",
    message: OutputPort,
    through: Optional[Callable[[OutputPort], OutputPort]] = None,
) -> ModelRendering:
    """The master's half of model-mediated teleoperation: ``message`` (the output port of what
    ``AddEnvironmentEstimation`` sent, received) unpacked into a ``ModelRenderer`` at the haptic
    rate; its cable forces (passed through ``through(port) -> port`` if given, e.g. a feedback
    watchdog) are displayed with the impedance's local terms (max length, bounds), and the
    slave error is not displayed. Returns ``ModelRendering``."""
    n = 3 * HAPTOCT.num_sections
    unpack = builder.AddNamedSystem("model_unpack", Demultiplexer(message_sizes(config)))
    renderer = builder.AddNamedSystem(
        "model_renderer",
        ModelRenderer(
            config.channel.model_renderer, rate=config.haptic_rate, dynamics=config.device
        ),
    )
    lengths = master.haptoct_device.GetOutputPort("cable_lengths")
    builder.Connect(message, unpack.get_input_port(0))
    builder.Connect(unpack.get_output_port(0), renderer.GetInputPort("model"))
    builder.Connect(unpack.get_output_port(1), renderer.GetInputPort("slave_error"))
    builder.Connect(lengths, renderer.GetInputPort("cable_lengths"))
    no_error = prediction = None
    proximal_params = proximal_model_params(config)
    if proximal_params is not None:
        # The proximal model's predicted error, displayed as the direct channel displays one.
        prediction = builder.AddNamedSystem(
            "proximal_prediction", ProximalPrediction(proximal_params, rate=config.haptic_rate)
        )
        to_master = builder.AddNamedSystem(
            "proximal_error_to_master", MatrixGain(error_to_master(config.robot.sections()))
        )
        builder.Connect(unpack.get_output_port(0), prediction.GetInputPort("model"))
        builder.Connect(unpack.get_output_port(2), prediction.GetInputPort("proximal_model"))
        builder.Connect(lengths, prediction.GetInputPort("cable_lengths"))
        builder.Connect(prediction.GetOutputPort("section_error"), to_master.get_input_port(0))
        builder.Connect(to_master.get_output_port(0), master.slave_error_input())
    else:
        no_error = builder.AddNamedSystem("no_error", ConstantVectorSource(np.zeros(n)))
        builder.Connect(no_error.get_output_port(0), master.slave_error_input())
    forces = renderer.GetOutputPort("cable_forces")
    total = master.display_forces(builder, forces if through is None else through(forces))
    return ModelRendering(unpack, renderer, no_error, total, prediction)


def AddModelMediatedChannel(
    builder: DiagramBuilder,
    master: HaptOctMaster,
    slave: Optional[OctArmSlave],
    config: "TeleopConfig",
) -> ModelMediatedChannel:
    """Join ``master`` and ``slave`` (None: a slave at rest, no model) by model-mediated
    teleoperation (``network.model_mediated``): the master's command forward over one
    ``NetworkLink``; back over the other, what ``AddEnvironmentEstimation`` computes on the
    slave (the model, from the surface's generalized contact forces and the command the slave
    received, and its section's command minus reached bends), rendered on the master by
    ``AddModelRendering``. Returns ``ModelMediatedChannel``."""
    sections = config.robot.sections() if slave is None else slave.model.sections
    n = 3 * HAPTOCT.num_sections
    forward = builder.AddNamedSystem(
        "link_master_to_slave",
        NetworkLink(n, config.master_to_slave, initial=rest_command(sections)),
    )
    back = builder.AddNamedSystem(
        "link_slave_to_master", NetworkLink(sum(message_sizes(config)), config.slave_to_master)
    )
    builder.Connect(
        master.master_kinematics.GetOutputPort("command"), forward.GetInputPort("input")
    )
    estimation = AddEnvironmentEstimation(builder, slave, config, forward.GetOutputPort("output"))
    builder.Connect(estimation.model_message.get_output_port(0), back.GetInputPort("input"))
    rendering = AddModelRendering(builder, master, config, back.GetOutputPort("output"))
    if slave is not None:
        builder.Connect(
            forward.GetOutputPort("output"), slave.slave_controller.GetInputPort("command")
        )
        builder.Connect(
            forward.GetOutputPort("age"), slave.slave_controller.GetInputPort("command_age")
        )
    renderer = rendering.model_renderer
    ports = {
        "cable_forces": master.displayed_forces(rendering.cable_force_sum),
        "felt_slave_error": renderer.GetOutputPort("cable_forces"),
        "environment_model": estimation.environment_estimator.GetOutputPort("model"),
        "rendered_model": renderer.GetOutputPort("rendered_model"),
    }
    if estimation.proximal_estimator is not None:
        ports["proximal_model"] = estimation.proximal_estimator.GetOutputPort("proximal_model")
        ports["predicted_proximal_error"] = rendering.proximal_prediction.GetOutputPort(
            "section_error"
        )
    return ModelMediatedChannel(
        forward,
        back,
        estimation.environment_estimator,
        estimation.slave_error_inputs,
        estimation.slave_error,
        estimation.model_message,
        rendering.model_unpack,
        renderer,
        rendering.no_error,
        rendering.cable_force_sum,
        forward.GetOutputPort("output"),
        ports,
    )


@dataclass
class ModelMediatedChannelConfig(ChannelConfigBase):
    """Model-mediated teleoperation: the slave sends a model of what it touches, the master
    renders it locally (``docs/model_mediated.md``)."""

    name: ClassVar[str] = "model_mediated"
    renders_locally: ClassVar[bool] = True
    """True: the master renders the model where the master is now (a one-way delay before the
    slave gets there)."""
    runs_distributed: ClassVar[bool] = True
    """True: ``continuum_drake.distributed`` runs it across two processes."""
    environment_estimator: EstimatorParams = field(default_factory=EstimatorParams)
    """The slave's environment estimator."""
    model_renderer: RendererParams = field(default_factory=RendererParams)
    """The master's model renderer."""
    proximal_model: Optional[ProximalModelParams] = None
    """The proximal model (``network.proximal_model``): the slave also fits how its proximal
    section gives way under the distal contact, and the master displays the predicted proximal
    error (2.4's unfelt proximal contact); None: the distal half-plane only. One process only:
    the LCM protocol's model message has no room for it."""

    def __post_init__(self) -> None:
        require_fields(self, skip=("proximal_model",))
        if self.proximal_model is not None:
            require_instance("channel.proximal_model", self.proximal_model, ProximalModelParams)
            sections = {
                "proximal_model.contact_section": self.proximal_model.contact_section,
                "environment_estimator.section": self.environment_estimator.section,
                "model_renderer.section": self.model_renderer.section,
            }
            if len(set(sections.values())) > 1:
                raise ValueError(
                    f"channel: the proximal model reads the modelled section's contact, so these "
                    f"must be one section: {sections}"
                )
        require_instance(
            "channel.environment_estimator", self.environment_estimator, EstimatorParams
        )
        require_instance("channel.model_renderer", self.model_renderer, RendererParams)

    def add(
        self,
        builder: DiagramBuilder,
        master: HaptOctMaster,
        slave: Optional[OctArmSlave],
        config: "TeleopConfig",
    ) -> ModelMediatedChannel:
        """``AddModelMediatedChannel``."""
        return AddModelMediatedChannel(builder, master, slave, config)

    def add_slave_half(
        self,
        builder: DiagramBuilder,
        slave: OctArmSlave,
        config: "TeleopConfig",
        command: OutputPort,
    ) -> EnvironmentEstimation:
        """The slave program's part: ``AddEnvironmentEstimation`` on the received ``command``;
        its ``model_message`` is what the slave sends."""
        self._refuse_proximal_model()
        return AddEnvironmentEstimation(builder, slave, config, command)

    def _refuse_proximal_model(self) -> None:
        if self.proximal_model is not None:
            raise ValueError(
                "channel.proximal_model: the two programs' LCM model message has no room for "
                "the proximal model; run it in one process (simulate_teleoperation)"
            )

    def add_master_half(
        self,
        builder: DiagramBuilder,
        master: HaptOctMaster,
        config: "TeleopConfig",
        error: OutputPort,
        model: OutputPort,
        fade: Callable[[OutputPort], OutputPort],
    ) -> ModelRendering:
        """The master program's part: the received ``model`` rendered (``AddModelRendering``),
        its forces through ``fade`` (the feedback watchdog)."""
        self._refuse_proximal_model()
        return AddModelRendering(builder, master, config, model, through=fade)


__all__ = [
    "AddEnvironmentEstimation",
    "AddModelMediatedChannel",
    "AddModelRendering",
    "EnvironmentEstimation",
    "ModelMediatedChannel",
    "ModelMediatedChannelConfig",
    "ModelRendering",
    "message_sizes",
]
