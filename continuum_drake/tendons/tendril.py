"""The tendon-driven Tendril (4.1.3) as a dynamic robot: ``TendrilConfig`` (its PCC model, tendon
routing and control mode), ``AddTendril`` (the ``PccPlant`` pulled by ``TendonActuation``) and
``AddTendrilSlave`` (with the ``TendonController`` reading the tendons' sensors), beside
``teleop.AddOctArmSlave``.

What ``AddTendrilSlave`` leaves unconnected is what a loop connects: ``tendril_controller.command``
(2N section bends U_i, V_i [rad]). The Tendril is a space robot (4.3.3): no gravity by default.
"""

from dataclasses import dataclass, field
from typing import Optional

from pydrake.systems.framework import DiagramBuilder, InputPort
from pydrake.systems.primitives import PassThrough

from continuum_drake.control.predictive import PredictiveController
from continuum_drake.control_settings import LAWS, MpcParams
from continuum_drake.params import NO_GRAVITY
from continuum_drake.pcc import PccModel, PccPlant, scaled_model
from continuum_drake.robot import RobotConfig
from continuum_drake.tendons.actuation import COMMAND_PORTS, TendonActuation
from continuum_drake.tendons.controller import TendonController, TendonControllerParams
from continuum_drake.tendons.routing import CONTROL_MODES, TendonGeometry, TendonRouting
from continuum_drake.tendons.tension_inputs import TensionInputs
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_instance,
    require_positive,
    require_time,
    require_vector,
)


@dataclass
class TendonDrive:
    """How a loop drives a tendon robot's tendons (``TeleopConfig.tendons``): their routing,
    what the motors are commanded in, and the controller's gains."""

    routing: TendonRouting = field(default_factory=TendonRouting)
    control: str = "tension"
    """"tension" or "displacement" (``tendons.CONTROL_MODES``)."""
    controller: TendonControllerParams = field(default_factory=TendonControllerParams)

    def __post_init__(self) -> None:
        require_fields(self)
        require_instance("tendons.routing", self.routing, TendonRouting)
        require_instance("tendons.controller", self.controller, TendonControllerParams)
        require_choice("tendons.control", self.control, CONTROL_MODES)


TENDRIL_SENSING = ("tendons", "ground_truth")
"""``TendrilConfig.sensing``'s choices."""


@dataclass
class TendrilConfig:
    """The tendon-driven Tendril, as a YAML configuration can give it."""

    robot: RobotConfig = field(
        default_factory=lambda: RobotConfig(preset="tendril3", segments_per_section=4)
    )
    """Its sections (a "tendril" preset, or any sections: every one gets tendons) and PCC
    model."""
    routing: TendonRouting = field(default_factory=TendonRouting)
    control: str = "tension"
    """What the motors are commanded in (``tendons.CONTROL_MODES``): "tension" or
    "displacement"."""
    controller: TendonControllerParams = field(default_factory=TendonControllerParams)
    time_step: float = 0.004
    """Update period of the discrete ``PccPlant`` [s]; 0 makes it continuous."""
    gravity: list[float] = field(default_factory=lambda: list(NO_GRAVITY))
    """Gravitational acceleration in the base frame [m/s^2] (none aboard the ISS)."""
    law: str = "pd"
    """``control_settings.LAWS``: "pd", the ``TendonController`` alone (statics' tensions and
    bend feedback), or "mpc", a ``control.PredictiveController`` of the tensions with the
    ``TendonController``'s as its fallback (needs tension control and ground-truth sensing)."""
    mpc: MpcParams = field(default_factory=MpcParams)
    """The predictive controller's settings (with ``law: mpc``)."""
    sensing: str = "tendons"
    """What the controllers read: "tendons" (the load cells and motor encoders only) or
    "ground_truth" (also the plant's state, by name: the predictive controller needs it, as
    the Tendril has no state estimator)."""
    model_mass_scale: float = 1.0
    """The controllers' model: its section masses over the plant's (1: exact)."""
    model_stiffness_scale: float = 1.0
    """The controllers' model: its section stiffnesses over the plant's."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_instance("robot", self.robot, RobotConfig)
        require_instance("routing", self.routing, TendonRouting)
        require_instance("controller", self.controller, TendonControllerParams)
        require_choice("control", self.control, CONTROL_MODES)
        require_time("time_step", self.time_step, zero=True)
        require_vector("gravity", self.gravity, 3, accepted="a finite 3-vector [m/s^2]")
        require_choice("law", self.law, LAWS)
        require_instance("mpc", self.mpc, MpcParams)
        require_choice("sensing", self.sensing, TENDRIL_SENSING)
        require_positive("model_mass_scale", self.model_mass_scale)
        require_positive("model_stiffness_scale", self.model_stiffness_scale)
        if self.law == "mpc" and self.control != "tension":
            raise ValueError("law 'mpc' commands tensions: it needs control 'tension'")
        if self.law == "mpc" and self.sensing != "ground_truth":
            raise ValueError(
                "law 'mpc' reads the robot's state, which the Tendril's load cells and encoders "
                "do not give: it needs sensing 'ground_truth' (by name)"
            )

    def model(self) -> PccModel:
        """The Tendril's ``PccModel`` (not extensible)."""
        return self.robot.model(gravity=tuple(self.gravity), extensible=False)

    def controller_model(self, model: PccModel) -> PccModel:
        """The controllers' model of the plant's ``model`` (``model_mass_scale``,
        ``model_stiffness_scale``; ``model`` itself when exact)."""
        return scaled_model(model, self.model_mass_scale, self.model_stiffness_scale)


@dataclass(frozen=True)
class TendrilRobot:
    """Handles of ``AddTendril`` (``controller`` None) and ``AddTendrilSlave`` (``command`` and
    ``predictive`` with ``law: mpc``)."""

    model: PccModel
    plant: PccPlant
    actuation: TendonActuation
    controller: Optional[TendonController] = None
    command: Optional[PassThrough] = None
    """The loop's bend command, fanned out to the controller and the predictive controller."""
    predictive: Optional[PredictiveController] = None

    def command_input(self) -> InputPort:
        """The input port the loop drives: the controller's bends (2N) [rad] for a slave, else the
        actuation's tensions [N] or motor positions [m]."""
        if self.command is not None:
            return self.command.get_input_port()
        if self.controller is not None:
            return self.controller.GetInputPort("command")
        return self.actuation.GetInputPort(COMMAND_PORTS[self.actuation.control])


def AddTendril(
    builder: DiagramBuilder, config: TendrilConfig, model: Optional[PccModel] = None
) -> TendrilRobot:
    """Add the Tendril: the ``PccPlant`` "tendril" of ``model`` (default ``config.model()``) and
    its ``TendonActuation`` "tendons" (``config.routing``, ``config.control``), the plant's state
    into the tendons and their generalized force into the plant's ``tau``. The tendons' command
    input is left for the caller; ``external_forces`` (loads, contact) too."""
    require_instance("config", config, TendrilConfig)
    model = config.model() if model is None else model
    plant = builder.AddNamedSystem("tendril", PccPlant(model, time_step=config.time_step))
    actuation = builder.AddNamedSystem(
        "tendons", TendonActuation(model, config.routing, config.control)
    )
    builder.Connect(plant.GetOutputPort("state"), actuation.GetInputPort("state"))
    builder.Connect(actuation.GetOutputPort("generalized_force"), plant.GetInputPort("tau"))
    return TendrilRobot(model, plant, actuation)


def AddTendrilSlave(builder: DiagramBuilder, config: TendrilConfig) -> TendrilRobot:
    """Add the Tendril of ``AddTendril`` driven by a ``TendonController`` "tendril_controller" that
    reads the tendons' load cells and motor encoders (nothing else of the robot). Its input
    ``command`` (2N section bends [rad]) is left for the loop."""
    robot = AddTendril(builder, config)
    model = config.controller_model(robot.model)
    controller = builder.AddNamedSystem(
        "tendril_controller",
        TendonController(model, config.routing, config.control, config.controller),
    )
    port = COMMAND_PORTS[config.control]
    for sensor in ("tensions", "motor_positions"):
        builder.Connect(robot.actuation.GetOutputPort(sensor), controller.GetInputPort(sensor))
    if config.law == "pd":
        builder.Connect(controller.GetOutputPort(port), robot.actuation.GetInputPort(port))
        return TendrilRobot(robot.model, robot.plant, robot.actuation, controller)
    # law "mpc": the tensions are the predictive controller's, the TendonController's its
    # fallback; both follow the loop's command.
    size = controller.GetInputPort("command").size()
    command = builder.AddNamedSystem("tendril_command", PassThrough(size))
    inputs = TensionInputs(
        TendonGeometry(model, config.routing),
        config.controller.pretension,
        config.controller.max_tension,
    )
    predictive = builder.AddNamedSystem(
        "predictive_controller",
        PredictiveController(model, inputs, config.controller.rate, config.mpc),
    )
    builder.Connect(command.get_output_port(), controller.GetInputPort("command"))
    builder.Connect(command.get_output_port(), predictive.GetInputPort("command"))
    builder.Connect(robot.plant.GetOutputPort("state"), predictive.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort(port), predictive.GetInputPort("fallback_tensions"))
    builder.Connect(predictive.GetOutputPort("tensions"), robot.actuation.GetInputPort(port))
    return TendrilRobot(robot.model, robot.plant, robot.actuation, controller, command, predictive)


__all__ = [
    "TENDRIL_SENSING",
    "AddTendril",
    "AddTendrilSlave",
    "TendonDrive",
    "TendrilConfig",
    "TendrilRobot",
]
