"""The tendon-driven Tendril (4.1.3) as a dynamic robot: ``TendrilConfig`` (its PCC model, tendon
routing, control mode, sensors and control law), ``AddTendril`` (the ``PccPlant`` pulled by
``TendonActuation``) and ``AddTendrilSlave`` (with the ``TendonController`` reading the tendons'
sensors, and the model-based controllers of ``control`` beside it), beside
``teleop.AddOctArmSlave``.

What ``AddTendrilSlave`` leaves unconnected is what a loop connects: ``tendril_controller.command``
(2N section bends U_i, V_i [rad]). The Tendril is a space robot (4.3.3): no gravity by default.
"""

from dataclasses import dataclass, field
from typing import Optional

from pydrake.systems.framework import DiagramBuilder, InputPort, LeafSystem, OutputPort
from pydrake.systems.primitives import Adder, PassThrough, Saturation

from continuum_drake.control.adaptive import AdaptiveFeedforward
from continuum_drake.control.predictive import PredictiveController
from continuum_drake.control.reaction_cancelling import ReactionCancelling
from continuum_drake.control_settings import LAWS, AdaptiveParams, MpcParams
from continuum_drake.params import NO_GRAVITY
from continuum_drake.pcc import PccModel, PccPlant, scaled_model
from continuum_drake.robot import RobotConfig
from continuum_drake.sensing.config import SensorConfig
from continuum_drake.sensing.sampled import SampledSensor
from continuum_drake.slave import FEEDFORWARDS
from continuum_drake.tendons.actuation import COMMAND_PORTS, TendonActuation
from continuum_drake.tendons.controller import TendonController, TendonControllerParams
from continuum_drake.tendons.routing import CONTROL_MODES, TendonGeometry, TendonRouting
from continuum_drake.tendons.state_estimator import TendonStateEstimator
from continuum_drake.tendons.tension_inputs import TensionInputs
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_instance,
    require_int,
    require_positive,
    require_time,
    require_vector,
)

TENDRIL_SENSING = ("tendons", "ground_truth")
"""``TendrilConfig.sensing``'s choices."""


def _tendril_adaptive_params() -> AdaptiveParams:
    return AdaptiveParams(force_scale=0.01)  # the Tendril's spring forces: 1/100 of the OctArm's


def check_tendril_law(prefix: str, law: str, feedforward: str, sensing: str, control: str) -> None:
    """The control law's choices of a ``TendrilConfig`` or ``TendonDrive``, and how they combine
    (``ValueError`` naming ``prefix``.field)."""
    require_choice(f"{prefix}law", law, LAWS)
    require_choice(f"{prefix}feedforward", feedforward, FEEDFORWARDS)
    require_choice(f"{prefix}sensing", sensing, TENDRIL_SENSING)
    if law == "mpc" and control != "tension":
        raise ValueError(f"{prefix}law 'mpc' commands tensions: it needs {prefix}control 'tension'")
    if feedforward != "none" and control != "tension":
        raise ValueError(
            f"{prefix}feedforward {feedforward!r} adds tensions: it needs {prefix}control 'tension'"
        )
    if law == "mpc" and feedforward != "none":
        raise ValueError(
            f"{prefix}law 'mpc' plans the tensions itself: it takes feedforward 'none', got "
            f"{feedforward!r}"
        )


@dataclass
class TendonDrive:
    """How a loop drives a tendon robot's tendons (``TeleopConfig.tendons``): their routing,
    what the motors are commanded in, the controller's gains and the control law (as
    ``TendrilConfig``'s)."""

    routing: TendonRouting = field(default_factory=TendonRouting)
    control: str = "tension"
    """"tension" or "displacement" (``tendons.CONTROL_MODES``)."""
    controller: TendonControllerParams = field(default_factory=TendonControllerParams)
    law: str = "pd"
    """``TendrilConfig.law``: "pd" (the ``TendonController``) or "mpc"."""
    feedforward: str = "none"
    """``TendrilConfig.feedforward``: "none", "reaction_cancelling" or "adaptive"."""
    mpc: MpcParams = field(default_factory=MpcParams)
    adaptive: AdaptiveParams = field(default_factory=_tendril_adaptive_params)
    sensing: str = "tendons"
    """``TendrilConfig.sensing``: the state the model-based controllers read, "tendons" (the
    ``TendonStateEstimator``'s) or "ground_truth" (the plant's, by name)."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_instance("tendons.routing", self.routing, TendonRouting)
        require_instance("tendons.controller", self.controller, TendonControllerParams)
        require_choice("tendons.control", self.control, CONTROL_MODES)
        require_instance("tendons.mpc", self.mpc, MpcParams)
        require_instance("tendons.adaptive", self.adaptive, AdaptiveParams)
        check_tendril_law("tendons.", self.law, self.feedforward, self.sensing, self.control)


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
    """``control_settings.LAWS``: "pd", the ``TendonController`` (statics' tensions and bend
    feedback), or "mpc", a ``control.PredictiveController`` of the tensions with the
    ``TendonController``'s as its fallback (needs tension control)."""
    feedforward: str = "none"
    """Model feed-forward added to the ``TendonController``'s tensions with law "pd"
    (``slave.FEEDFORWARDS``): "none", "reaction_cancelling" (``control.ReactionCancelling`` on
    the proximal section's tendons) or "adaptive" (``control.AdaptiveFeedforward``); needs
    tension control."""
    mpc: MpcParams = field(default_factory=MpcParams)
    """The predictive controller's settings (with ``law: mpc``)."""
    adaptive: AdaptiveParams = field(default_factory=_tendril_adaptive_params)
    """The adaptive feed-forward's settings (with ``feedforward: adaptive``; the Tendril's
    spring forces are a hundredth of the OctArm's)."""
    sensing: str = "tendons"
    """The state the model-based controllers read: "tendons", the ``TendonStateEstimator``'s
    from the load cells and motor encoders (what the robot has), or "ground_truth", the
    plant's, by name. The ``TendonController`` reads the tendons' sensors either way."""
    load_cells: SensorConfig = field(default_factory=SensorConfig)
    """The motor-side tension sensors [N] every controller reads: off (the default) is ideal;
    on, ``sensing.SampledSensor`` gives them rate, noise, bias and quantisation."""
    motor_encoders: SensorConfig = field(default_factory=SensorConfig)
    """The motor position sensors [m], as ``load_cells``."""
    sensor_seed: int = 0
    """Seed of the sensors' noise (the load cells stream 0, the encoders 1)."""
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
        require_instance("mpc", self.mpc, MpcParams)
        require_instance("adaptive", self.adaptive, AdaptiveParams)
        require_instance("load_cells", self.load_cells, SensorConfig)
        require_instance("motor_encoders", self.motor_encoders, SensorConfig)
        require_int("sensor_seed", self.sensor_seed, 0, 2**31 - 1)
        require_positive("model_mass_scale", self.model_mass_scale)
        require_positive("model_stiffness_scale", self.model_stiffness_scale)
        check_tendril_law("", self.law, self.feedforward, self.sensing, self.control)

    @property
    def model_based(self) -> bool:
        """True when a controller of ``control`` runs (law "mpc" or a feed-forward)."""
        return self.law == "mpc" or self.feedforward != "none"

    def model(self) -> PccModel:
        """The Tendril's ``PccModel`` (not extensible)."""
        return self.robot.model(gravity=tuple(self.gravity), extensible=False)

    def controller_model(self, model: PccModel) -> PccModel:
        """The controllers' model of the plant's ``model`` (``model_mass_scale``,
        ``model_stiffness_scale``; ``model`` itself when exact)."""
        return scaled_model(model, self.model_mass_scale, self.model_stiffness_scale)


@dataclass(frozen=True)
class TendrilRobot:
    """Handles of ``AddTendril`` (``controller`` None) and ``AddTendrilSlave`` (``command``,
    ``estimator``, ``model_based`` when a model-based controller runs)."""

    model: PccModel
    plant: PccPlant
    actuation: TendonActuation
    controller: Optional[TendonController] = None
    command: Optional[PassThrough] = None
    """The loop's bend command, fanned out to the controllers."""
    model_based: Optional[LeafSystem] = None
    """The ``control.PredictiveController``, ``ReactionCancelling`` or
    ``AdaptiveFeedforward``."""
    estimator: Optional[TendonStateEstimator] = None
    """The state from the tendons' sensors (``sensing: tendons`` with a model-based
    controller)."""

    @property
    def predictive(self) -> Optional[PredictiveController]:
        """The predictive controller (law "mpc"), else None."""
        return self.model_based if isinstance(self.model_based, PredictiveController) else None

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


def _tendon_sensors(builder: DiagramBuilder, config: TendrilConfig, robot) -> dict:
    """{"tensions", "motor_positions"}: the sensors' output ports, through a ``SampledSensor``
    each where ``config`` turns it on."""
    ports = {}
    channels = (("tensions", config.load_cells, 0), ("motor_positions", config.motor_encoders, 1))
    for name, sensor, stream in channels:
        port = robot.actuation.GetOutputPort(name)
        if sensor.enabled:
            sampled = builder.AddNamedSystem(
                f"{name}_sensor", SampledSensor(port.size(), sensor, config.sensor_seed, stream)
            )
            builder.Connect(port, sampled.get_input_port(0))
            port = sampled.GetOutputPort("measurement")
        ports[name] = port
    return ports


def _state_for_model(
    builder: DiagramBuilder, config: TendrilConfig, robot, model: PccModel, sensors: dict
) -> tuple[OutputPort, Optional[TendonStateEstimator]]:
    """The state the model-based controllers read (``config.sensing``), and its estimator."""
    if config.sensing == "ground_truth":
        return robot.plant.GetOutputPort("state"), None
    estimator = builder.AddNamedSystem(
        "tendon_state_estimator",
        TendonStateEstimator(model, config.routing, config.controller.rate),
    )
    for name, port in sensors.items():
        builder.Connect(port, estimator.GetInputPort(name))
    return estimator.GetOutputPort("state"), estimator


def AddTendrilSlave(builder: DiagramBuilder, config: TendrilConfig) -> TendrilRobot:
    """Add the Tendril of ``AddTendril`` driven by a ``TendonController`` "tendril_controller" that
    reads the tendons' load cells and motor encoders (nothing else of the robot), and, when
    ``config`` asks, a model-based controller of ``control`` on the controllers' model
    (``controller_model``): law "mpc" plans the tensions with the ``TendonController``'s as the
    fallback; a feed-forward's tensions are added to the ``TendonController``'s and the sum
    held within [pretension, max_tension]. They read the state ``config.sensing`` names. Input
    ``command`` (2N section bends [rad]) is left for the loop."""
    robot = AddTendril(builder, config)
    model = config.controller_model(robot.model)
    controller = builder.AddNamedSystem(
        "tendril_controller",
        TendonController(model, config.routing, config.control, config.controller),
    )
    port = COMMAND_PORTS[config.control]
    sensors = _tendon_sensors(builder, config, robot)
    for name, sensor in sensors.items():
        builder.Connect(sensor, controller.GetInputPort(name))
    if not config.model_based:
        builder.Connect(controller.GetOutputPort(port), robot.actuation.GetInputPort(port))
        return TendrilRobot(robot.model, robot.plant, robot.actuation, controller)
    size = controller.GetInputPort("command").size()
    command = builder.AddNamedSystem("tendril_command", PassThrough(size))
    builder.Connect(command.get_output_port(), controller.GetInputPort("command"))
    state, estimator = _state_for_model(builder, config, robot, model, sensors)
    p = config.controller
    inputs = TensionInputs(TendonGeometry(model, config.routing), p.pretension, p.max_tension)
    applied = robot.actuation.GetInputPort(port)
    if config.law == "mpc":
        system = PredictiveController(model, inputs, p.rate, config.mpc)
        model_based = builder.AddNamedSystem("predictive_controller", system)
        builder.Connect(
            controller.GetOutputPort(port), model_based.GetInputPort("fallback_tensions")
        )
        builder.Connect(model_based.GetOutputPort("tensions"), applied)
    else:
        if config.feedforward == "reaction_cancelling":
            system = ReactionCancelling(model, inputs, p.rate)
        else:
            system = AdaptiveFeedforward(model, inputs, p.rate, config.adaptive)
        model_based = builder.AddNamedSystem(config.feedforward, system)
        total = builder.AddNamedSystem("tension_total", Adder(2, inputs.size))
        limit = builder.AddNamedSystem(
            "tension_limit",
            Saturation([p.pretension] * inputs.size, [p.max_tension] * inputs.size),
        )
        builder.Connect(controller.GetOutputPort(port), total.get_input_port(0))
        builder.Connect(model_based.GetOutputPort("tension_correction"), total.get_input_port(1))
        builder.Connect(total.get_output_port(), limit.get_input_port())
        builder.Connect(limit.get_output_port(), applied)
        # Reaction cancelling reads the TendonController's tensions (as the OctArm's reads the
        # PD's pressures); the adaptive law regresses on the load cells' (what the tendons
        # really pulled).
        if config.feedforward == "reaction_cancelling":
            measured = controller.GetOutputPort(port)
        else:
            measured = sensors["tensions"]
        builder.Connect(measured, model_based.GetInputPort("tensions"))
    builder.Connect(state, model_based.GetInputPort("state"))
    if model_based.HasInputPort("command"):
        builder.Connect(command.get_output_port(), model_based.GetInputPort("command"))
    return TendrilRobot(
        robot.model, robot.plant, robot.actuation, controller, command, model_based, estimator
    )


__all__ = [
    "TENDRIL_SENSING",
    "AddTendril",
    "AddTendrilSlave",
    "TendonDrive",
    "TendrilConfig",
    "TendrilRobot",
    "check_tendril_law",
]
