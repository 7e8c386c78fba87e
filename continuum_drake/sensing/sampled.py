"""``SampledSensor``: what a real sensor makes of an ideal signal (sampling, latency, bias,
noise, quantisation)."""

from typing import Optional

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from continuum_drake.sensing.config import SensorConfig
from continuum_drake.validation import require_instance, require_int


class SampledSensor(LeafSystem):
    """One sensor channel of ``config`` (``SensorConfig``) on an ideal ``size``-vector signal.

    .. pydrake_system::

        name: SampledSensor
        input_ports:
        - ideal
        output_ports:
        - measurement
        - sequence

    Every 1/``config.rate`` s (from t = 0) it takes a reading of ``ideal``: plus
    ``config.bias``, plus Gaussian noise of standard deviation ``config.noise`` drawn from the
    stream (``seed``, ``stream``, sample index) (the same run gives the same noise, whatever
    else runs), rounded to multiples of ``config.quantization``. The reading is delivered
    ``config.latency_samples`` samples later; with no latency, at once: a discrete update at a
    sample time reads the reading taken then (``measurement`` is direct feedthrough of
    ``ideal`` at sample times), as a controller that samples and then computes in one tick
    does. ``measurement`` holds the newest delivered reading (``initial``, zeros by default,
    before the first), and ``sequence`` counts the readings delivered so far (an estimator
    fuses a reading once, when it changes). The readings in flight are discrete state in the
    Context; a run starts at t = 0 (sample k is due at k / rate)."""

    def __init__(
        self,
        size: int,
        config: SensorConfig,
        seed: int = 0,
        stream: int = 0,
        initial: Optional[np.ndarray] = None,
    ) -> None:
        LeafSystem.__init__(self)
        require_int("size", size, 1)
        require_instance("config", config, SensorConfig)
        require_int("seed", seed, 0)
        require_int("stream", stream, 0)
        self.size, self.config, self.seed, self.stream = int(size), config, int(seed), int(stream)
        self.latency = config.latency_samples
        self.period = 1.0 / config.rate
        initial = np.zeros(size) if initial is None else np.asarray(initial, dtype=float)
        if initial.shape != (size,) or not np.all(np.isfinite(initial)):
            raise ValueError(f"initial must be {size} finite numbers, got {initial!r:.100}")
        self._ideal = self.DeclareVectorInputPort("ideal", size)
        # [readings taken, the newest latency + 1 readings (initial before any), oldest first]
        x0 = np.concatenate([[0.0], np.tile(initial, self.latency + 1)])
        self.sensor_state = self.DeclareDiscreteState(BasicVector(x0))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)
        self.DeclareVectorOutputPort("measurement", size, self._measurement)
        self.DeclareVectorOutputPort(
            "sequence",
            1,
            lambda c, o: o.SetFromVector([max(0.0, self._taken(c) + self._due(c) - self.latency)]),
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()},
        )

    def _taken(self, context) -> float:
        return float(context.get_discrete_state(self.sensor_state).get_value()[0])

    def _due(self, context) -> int:
        """1 when a sample is due at the context's time and not yet taken (a discrete update at
        a sample time sees this), else 0."""
        return int(context.get_time() >= self._taken(context) * self.period - 1e-9)

    def _measurement(self, context, output):
        x = context.get_discrete_state(self.sensor_state).get_value()
        n, queue = self.size, x[1:]
        if not self._due(context):
            output.SetFromVector(queue[:n])  # delivered at the last sample time
        elif self.latency == 0:
            output.SetFromVector(self.reading(self._ideal.Eval(context), int(x[0])))
        else:
            output.SetFromVector(queue[n : 2 * n])  # delivered now, taken latency samples ago

    def reading(self, ideal: np.ndarray, index: int) -> np.ndarray:
        """The reading sample ``index`` makes of ``ideal``: bias, noise, quantisation."""
        c = self.config
        value = np.asarray(ideal, dtype=float) + c.bias
        if c.noise > 0:
            rng = np.random.default_rng((self.seed, self.stream, int(index)))
            value = value + rng.normal(0.0, c.noise, self.size)
        if c.quantization > 0:
            value = np.round(value / c.quantization) * c.quantization
        return value

    def _sample(self, context, discrete_state):
        x = context.get_discrete_state(self.sensor_state).get_value()
        taken = int(x[0])
        reading = self.reading(self._ideal.Eval(context), taken)
        queue = np.concatenate([x[1 + self.size :], reading])
        discrete_state.get_mutable_vector(self.sensor_state).SetFromVector(
            np.concatenate([[taken + 1.0], queue])
        )


__all__ = ["SampledSensor"]
