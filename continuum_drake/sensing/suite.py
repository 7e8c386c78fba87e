"""``AddSensors``: a PCC plant's sensor suite (``SensorSuiteConfig``) as ``SampledSensor``s on
the plant's signals; ``AddStateEstimator``: the ``PccKalmanFilter`` that reads them; and
``AddEstimatedSensing``: both, with the contact estimator, as a closed loop reads them
(``EstimationConfig``; the loops' ``sensing`` choice, ``SENSING``)."""

from dataclasses import dataclass, field
from typing import Optional

from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort

from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.sensing.config import SensorSuiteConfig
from continuum_drake.sensing.contact import ContactObserverConfig, MomentumObserver
from continuum_drake.sensing.imu import ImuArray
from continuum_drake.sensing.kalman import KalmanConfig, PccKalmanFilter
from continuum_drake.sensing.sampled import SampledSensor
from continuum_drake.validation import require_fields, require_instance

SENSING = ("ground_truth", "estimated")
"""What a closed loop reads: ``ground_truth`` (the simulated plant's own signals: its muscle
lengths, bends and contact forces) or ``estimated`` (``AddEstimatedSensing``: sensors, the
state estimator and the contact estimator)."""


@dataclass
class Sensors:
    """Handles of ``AddSensors``: ``channels`` {name: SampledSensor} of the enabled channels,
    and the ``ImuArray`` (None without gyros or accelerometers); or a real device's readings
    (``ports`` only)."""

    config: SensorSuiteConfig
    channels: dict = field(default_factory=dict)
    imus: Optional[ImuArray] = None
    ports: dict = field(default_factory=dict)
    """{channel: (measurement port, sequence port)}: the ``SampledSensor``s' (filled by
    ``AddSensors``), or a real device's (``hardware.OctArmValves``)."""

    def measurement(self, name: str) -> OutputPort:
        """The ``measurement`` port of channel ``name`` (ValueError naming it when it is off)."""
        if name not in self.ports:
            raise ValueError(f"sensor channel {name!r} is not enabled ({sorted(self.ports)})")
        return self.ports[name][0]


def AddSensors(
    builder: DiagramBuilder,
    plant: PccPlant,
    config: SensorSuiteConfig,
    pressures: Optional[OutputPort] = None,
    prefix: str = "",
) -> Sensors:
    """Add the enabled channels of ``config`` on ``plant``: ``encoders`` on its tendon lengths,
    ``gyros`` and ``accelerometers`` on an ``ImuArray`` of its state and acceleration,
    ``marker`` on its tip position, and ``pressures`` on the ``pressures`` port given (the
    regulators' output; required when that channel is on). Each channel draws its own noise
    stream of ``config.seed``. Returns ``Sensors``."""
    require_instance("plant", plant, PccPlant)
    require_instance("config", config, SensorSuiteConfig)
    model = plant.model
    sensors = Sensors(config)
    enabled = config.enabled()
    if "gyros" in enabled or "accelerometers" in enabled:
        imus = builder.AddNamedSystem(f"{prefix}imus", ImuArray(model))
        builder.Connect(plant.GetOutputPort("state"), imus.GetInputPort("state"))
        builder.Connect(
            plant.GetOutputPort("generalized_acceleration"),
            imus.GetInputPort("generalized_acceleration"),
        )
        sensors.imus = imus
    sources = {
        "encoders": plant.GetOutputPort("tendon_lengths"),
        "pressures": pressures,
        "gyros": sensors.imus.GetOutputPort("angular_velocity") if sensors.imus else None,
        "accelerometers": sensors.imus.GetOutputPort("specific_force") if sensors.imus else None,
        "marker": plant.GetOutputPort("tip_position"),
    }
    initial = _initial_readings(model, sensors)
    for stream, name in enumerate(SensorSuiteConfig.CHANNELS):
        if name not in enabled:
            continue
        source = sources[name]
        if source is None:
            raise ValueError("the pressures channel is on: pass the regulators' pressures port")
        sensor = builder.AddNamedSystem(
            f"{prefix}{name}_sensor",
            SampledSensor(
                source.size(), getattr(config, name), config.seed, stream, initial.get(name)
            ),
        )
        builder.Connect(source, sensor.GetInputPort("ideal"))
        sensors.channels[name] = sensor
        sensors.ports[name] = (
            sensor.GetOutputPort("measurement"),
            sensor.GetOutputPort("sequence"),
        )
    return sensors


def _initial_readings(model: PccModel, sensors: Sensors) -> dict:
    """What each channel reads before its first delivery: the straight robot at rest."""
    q = model.rest_q
    readings = {"encoders": model.tendon_lengths(q), "marker": model.tip_position(q)}
    if sensors.imus is not None:
        kin = sensors.imus.kinematics
        scratch = kin.scratch()
        readings["accelerometers"] = kin.static_specific_forces(scratch, q)
    return readings


def AddStateEstimator(
    builder: DiagramBuilder,
    model: PccModel,
    sensors: Sensors,
    tau: OutputPort,
    config: Optional[KalmanConfig] = None,
    name: str = "state_estimator",
) -> PccKalmanFilter:
    """Add a ``PccKalmanFilter`` of ``model`` (the estimator's model: it may differ from the
    plant's) that fuses every enabled channel of ``sensors`` it knows and predicts under
    ``tau`` (the actuators' generalized force). Returns the filter."""
    estimator = builder.AddNamedSystem(name, PccKalmanFilter(model, sensors.config, config))
    builder.Connect(tau, estimator.GetInputPort("tau"))
    for channel in estimator.channels:
        if channel not in sensors.ports:
            raise ValueError(f"sensors have no {channel!r} readings ({sorted(sensors.ports)})")
        measurement, sequence = sensors.ports[channel]
        builder.Connect(measurement, estimator.GetInputPort(channel))
        builder.Connect(sequence, estimator.GetInputPort(f"{channel}_sequence"))
    return estimator


@dataclass
class EstimationConfig:
    """What ``sensing: estimated`` runs: the ``sensors`` (default: encoders, pressures, gyros
    and accelerometers with their noise), the ``state_estimator`` and the
    ``contact_estimator``."""

    sensors: SensorSuiteConfig = field(default_factory=SensorSuiteConfig)
    state_estimator: KalmanConfig = field(default_factory=KalmanConfig)
    contact_estimator: ContactObserverConfig = field(default_factory=ContactObserverConfig)

    def __post_init__(self):
        require_fields(self)
        require_instance("sensors", self.sensors, SensorSuiteConfig)
        require_instance("state_estimator", self.state_estimator, KalmanConfig)
        require_instance("contact_estimator", self.contact_estimator, ContactObserverConfig)
        if not self.sensors.pressures.enabled:
            raise ValueError(
                "sensors.pressures must be enabled: the estimators take the actuators' force "
                "from the measured pressures"
            )


@dataclass(frozen=True)
class EstimatedSensing:
    """Handles of ``AddEstimatedSensing``; ``ports`` name what a loop reads instead of the
    plant's ground truth: ``tendon_lengths`` (3N [m]), ``section_bends``, ``state``
    ([q; qd]), ``contact_forces`` (nq, the contact estimator's generalized force) and
    ``actuator_forces`` (nq, from the measured pressures)."""

    sensors: Sensors
    actuation: LeafSystem
    state_estimator: PccKalmanFilter
    contact_estimator: MomentumObserver
    ports: dict


def AddEstimatedSensing(
    builder: DiagramBuilder,
    plant: PccPlant,
    model: PccModel,
    config: EstimationConfig,
    pressures: OutputPort,
    actuation: LeafSystem,
    prefix: str = "",
) -> EstimatedSensing:
    """Sense ``plant`` as the hardware does (``config.sensors``, the pressures channel on the
    regulators' ``pressures``), map the measured pressures to generalized forces through
    ``actuation`` (a system from pressures to tau; added here, e.g.
    ``slave.make_muscle_actuation``), and estimate the state (``PccKalmanFilter`` of ``model``,
    the estimator's) and the contact force (``MomentumObserver`` on the estimate) from them.
    Returns ``EstimatedSensing``."""
    require_instance("config", config, EstimationConfig)
    sensors = AddSensors(builder, plant, config.sensors, pressures, prefix)
    return AddEstimators(builder, model, config, sensors, actuation, prefix)


def AddEstimators(
    builder: DiagramBuilder,
    model: PccModel,
    config: EstimationConfig,
    sensors: Sensors,
    actuation: LeafSystem,
    prefix: str = "",
) -> EstimatedSensing:
    """The estimators of ``AddEstimatedSensing`` on readings already in the diagram:
    ``sensors`` (``Sensors``; its ``pressures`` channel through ``actuation`` gives the
    actuators' force), e.g. a real OctArm's (``hardware.OctArmValves``)."""
    builder.AddNamedSystem(f"{prefix}measured_actuation", actuation)
    builder.Connect(sensors.measurement("pressures"), actuation.get_input_port(0))
    tau = actuation.get_output_port(0)
    estimator = AddStateEstimator(
        builder, model, sensors, tau, config.state_estimator, f"{prefix}state_estimator"
    )
    observer = builder.AddNamedSystem(
        f"{prefix}contact_estimator", MomentumObserver(model, config.contact_estimator)
    )
    builder.Connect(estimator.GetOutputPort("state"), observer.GetInputPort("state"))
    builder.Connect(tau, observer.GetInputPort("tau"))
    ports = {
        name: estimator.GetOutputPort(name) for name in ("tendon_lengths", "section_bends", "state")
    }
    ports["contact_forces"] = observer.GetOutputPort("external_force")
    ports["actuator_forces"] = tau
    return EstimatedSensing(sensors, actuation, estimator, observer, ports)


__all__ = [
    "SENSING",
    "AddEstimatedSensing",
    "AddEstimators",
    "AddSensors",
    "AddStateEstimator",
    "EstimatedSensing",
    "EstimationConfig",
    "Sensors",
]
