"""Sensing a PCC robot as the hardware does (3.3.2, 3.5, 5.1.3): sensor models
(``SampledSensor`` on ideal signals, ``ImuArray``), their configuration (``SensorConfig``,
``SensorSuiteConfig``), ``AddSensors``, the dynamic state estimator ``PccKalmanFilter``
(``AddStateEstimator``), its reference ``batch_smooth`` and the contact estimator
``MomentumObserver``. See
``docs/estimation.md``."""

from continuum_drake.sensing.config import MAX_LATENCY_SAMPLES, SensorConfig, SensorSuiteConfig
from continuum_drake.sensing.contact import ContactObserverConfig, MomentumObserver
from continuum_drake.sensing.imu import ImuArray, ImuPlacement, SensorKinematics, imu_placements
from continuum_drake.sensing.kalman import (
    MEASUREMENTS,
    KalmanConfig,
    PccKalmanFilter,
    measurement_variance,
    normalised_error_squared,
)
from continuum_drake.sensing.sampled import SampledSensor
from continuum_drake.sensing.smoother import SensorLog, SmootherResult, batch_smooth
from continuum_drake.sensing.suite import (
    SENSING,
    AddEstimatedSensing,
    AddEstimators,
    AddSensors,
    AddStateEstimator,
    EstimatedSensing,
    EstimationConfig,
    Sensors,
)

__all__ = [
    "MAX_LATENCY_SAMPLES",
    "MEASUREMENTS",
    "SENSING",
    "AddEstimatedSensing",
    "AddEstimators",
    "AddSensors",
    "AddStateEstimator",
    "ContactObserverConfig",
    "EstimatedSensing",
    "EstimationConfig",
    "ImuArray",
    "ImuPlacement",
    "KalmanConfig",
    "MomentumObserver",
    "PccKalmanFilter",
    "SampledSensor",
    "SensorConfig",
    "SensorKinematics",
    "SensorLog",
    "SensorSuiteConfig",
    "Sensors",
    "SmootherResult",
    "batch_smooth",
    "imu_placements",
    "measurement_variance",
    "normalised_error_squared",
]
