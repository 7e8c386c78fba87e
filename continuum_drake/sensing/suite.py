"""``AddSensors``: a PCC plant's sensor suite (``SensorSuiteConfig``) as ``SampledSensor``s on
the plant's signals, and ``AddStateEstimator``: the ``PccKalmanFilter`` that reads them."""

from dataclasses import dataclass, field
from typing import Optional

from pydrake.systems.framework import DiagramBuilder, OutputPort

from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.sensing.config import SensorSuiteConfig
from continuum_drake.sensing.imu import ImuArray
from continuum_drake.sensing.kalman import KalmanConfig, PccKalmanFilter
from continuum_drake.sensing.sampled import SampledSensor
from continuum_drake.validation import require_instance


@dataclass
class Sensors:
    """Handles of ``AddSensors``: ``channels`` {name: SampledSensor} of the enabled channels,
    and the ``ImuArray`` (None without gyros or accelerometers)."""

    config: SensorSuiteConfig
    channels: dict = field(default_factory=dict)
    imus: Optional[ImuArray] = None

    def measurement(self, name: str) -> OutputPort:
        """The ``measurement`` port of channel ``name`` (ValueError naming it when it is off)."""
        if name not in self.channels:
            raise ValueError(f"sensor channel {name!r} is not enabled ({sorted(self.channels)})")
        return self.channels[name].GetOutputPort("measurement")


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
    config: KalmanConfig = KalmanConfig(),
    name: str = "state_estimator",
) -> PccKalmanFilter:
    """Add a ``PccKalmanFilter`` of ``model`` (the estimator's model: it may differ from the
    plant's) that fuses every enabled channel of ``sensors`` it knows and predicts under
    ``tau`` (the actuators' generalized force). Returns the filter."""
    estimator = builder.AddNamedSystem(name, PccKalmanFilter(model, sensors.config, config))
    builder.Connect(tau, estimator.GetInputPort("tau"))
    for channel in estimator.channels:
        sensor = sensors.channels[channel]
        builder.Connect(sensor.GetOutputPort("measurement"), estimator.GetInputPort(channel))
        builder.Connect(
            sensor.GetOutputPort("sequence"), estimator.GetInputPort(f"{channel}_sequence")
        )
    return estimator


__all__ = ["AddSensors", "AddStateEstimator", "Sensors"]
