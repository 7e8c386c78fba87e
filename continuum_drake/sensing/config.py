"""What each sensor of a robot measures and how badly: ``SensorConfig`` (rate, latency, noise,
bias, quantisation) and ``SensorSuiteConfig``, the OctArm's suite of 3.3.2 (string encoders,
regulator pressures, IMUs, the camera's tip marker). Dataclasses that load from YAML
(``config_io``)."""

import math
from dataclasses import dataclass, field

from continuum_drake.validation import (
    require,
    require_bool,
    require_fields,
    require_int,
    require_nonnegative,
    require_rate,
    require_time,
)


@dataclass
class SensorConfig:
    """One sensor channel: sampled every 1/``rate`` s, each reading delivered ``latency`` s
    after it was taken (rounded up to whole samples), with a constant ``bias`` plus zero-mean
    Gaussian ``noise`` (standard deviation) added to every entry, then rounded to multiples of
    ``quantization`` (0: none). Units are the measurement's (m, Pa, rad/s, m/s^2). Off unless
    ``enabled``."""

    enabled: bool = False
    rate: float = 250.0
    """Samples per second [Hz]."""
    latency: float = 0.0
    """Delay from sampling to delivery [s]."""
    noise: float = 0.0
    """Standard deviation of the white noise on each entry (measurement units)."""
    bias: float = 0.0
    """Constant offset of each entry (measurement units)."""
    quantization: float = 0.0
    """Resolution: readings are multiples of it (0: continuous)."""

    def __post_init__(self):
        require_fields(self)
        require_bool("enabled", self.enabled)
        require_rate("rate", self.rate)
        require_time("latency", self.latency, zero=True)
        if self.latency * self.rate > MAX_LATENCY_SAMPLES:
            raise ValueError(
                f"latency must be at most {MAX_LATENCY_SAMPLES} samples (latency x rate), got "
                f"{self.latency} s at {self.rate} Hz"
            )
        require_nonnegative("noise", self.noise)
        require("bias", self.bias)
        require_nonnegative("quantization", self.quantization)

    @property
    def latency_samples(self) -> int:
        """Whole samples between taking a reading and delivering it (latency rounded up)."""
        return int(math.ceil(self.latency * self.rate - 1e-9))


MAX_LATENCY_SAMPLES = 1000
"""Most samples a sensor may hold in flight (latency x rate)."""


def _encoders() -> SensorConfig:
    return SensorConfig(enabled=True, rate=250.0, noise=2e-4, quantization=1e-5)


def _pressures() -> SensorConfig:
    return SensorConfig(enabled=True, rate=250.0, noise=500.0, quantization=100.0)


def _gyros() -> SensorConfig:
    return SensorConfig(enabled=True, rate=250.0, noise=0.01, bias=0.0)


def _accelerometers() -> SensorConfig:
    return SensorConfig(enabled=True, rate=250.0, noise=0.05)


def _marker() -> SensorConfig:
    return SensorConfig(enabled=False, rate=30.0, latency=0.033, noise=0.002)


@dataclass
class SensorSuiteConfig:
    """The OctArm's sensors (3.3.2): a string encoder per muscle (its length [m]), the
    regulators' pressure sensors [Pa], an IMU at the midpoint and the end of every section
    (gyroscopes [rad/s] and accelerometers [m/s^2], each in its segment's frame; the base IMU
    of 3.3.2 is the previous section's end, or the fixed base), and a camera's tip marker [m].
    Noise draws are seeded by ``seed`` (each channel its own stream)."""

    encoders: SensorConfig = field(default_factory=_encoders)
    pressures: SensorConfig = field(default_factory=_pressures)
    gyros: SensorConfig = field(default_factory=_gyros)
    accelerometers: SensorConfig = field(default_factory=_accelerometers)
    marker: SensorConfig = field(default_factory=_marker)
    seed: int = 0

    def __post_init__(self):
        require_fields(self)
        require_int("seed", self.seed, 0, 2**31 - 1)

    CHANNELS = ("encoders", "pressures", "gyros", "accelerometers", "marker")
    """The sensor channels, in the order their noise streams are seeded."""

    def enabled(self) -> tuple[str, ...]:
        """The names of the channels that are on."""
        return tuple(name for name in self.CHANNELS if getattr(self, name).enabled)


__all__ = ["MAX_LATENCY_SAMPLES", "SensorConfig", "SensorSuiteConfig"]
