"""``SampledSensor``: what a real sensor makes of an ideal signal (sampling, latency, bias,
noise, quantisation)."""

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
    ``config.latency_samples`` samples later. ``measurement`` holds the newest delivered
    reading (``initial``, zeros by default, before the first), and
    ``sequence`` counts the readings delivered so far (an estimator fuses a reading once, when
    it changes). All of it is discrete state in the Context."""

    def __init__(
        self, size: int, config: SensorConfig, seed: int = 0, stream: int = 0, initial=None
    ) -> None:
        LeafSystem.__init__(self)
        require_int("size", size, 1)
        require_instance("config", config, SensorConfig)
        require_int("seed", seed, 0)
        require_int("stream", stream, 0)
        self.size, self.config, self.seed, self.stream = int(size), config, int(seed), int(stream)
        self.latency = config.latency_samples
        initial = np.zeros(size) if initial is None else np.asarray(initial, dtype=float)
        if initial.shape != (size,) or not np.all(np.isfinite(initial)):
            raise ValueError(f"initial must be {size} finite numbers, got {initial!r:.100}")
        self._ideal = self.DeclareVectorInputPort("ideal", size)
        # [delivered (size), readings taken, in flight (latency x size), oldest first]
        x0 = np.concatenate([initial, [0.0], np.tile(initial, self.latency)])
        self.sensor_state = self.DeclareDiscreteState(BasicVector(x0))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / config.rate, 0.0, self._sample)
        self.DeclareVectorOutputPort(
            "measurement",
            size,
            lambda c, o: o.SetFromVector(
                c.get_discrete_state(self.sensor_state).get_value()[:size]
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "sequence",
            1,
            lambda c, o: o.SetFromVector([max(0.0, self._taken(c) - self.latency)]),
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _taken(self, context) -> float:
        return float(context.get_discrete_state(self.sensor_state).get_value()[self.size])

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
        n, taken = self.size, int(x[self.size])
        reading = self.reading(self._ideal.Eval(context), taken)
        if self.latency == 0:
            delivered, flight = reading, x[n + 1 :]
        else:
            queue = np.concatenate([x[n + 1 :], reading])
            delivered = queue[:n] if taken >= self.latency else x[:n]
            flight = queue[n:]
        discrete_state.get_mutable_vector(self.sensor_state).SetFromVector(
            np.concatenate([delivered, [taken + 1.0], flight])
        )


__all__ = ["SampledSensor"]
