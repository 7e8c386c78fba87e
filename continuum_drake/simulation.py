"""One simulation loop for every diagram: ``run_diagram`` (Drake ``SimulatorConfig``, progress,
early stop), ``ProgressPrinter`` and ``one_blas_thread``."""

import contextlib
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Context, EventStatus, System

from continuum_drake.validation import require, require_choice, require_positive


def one_blas_thread() -> contextlib.AbstractContextManager:
    """A context manager: numpy's BLAS runs on one thread inside it. Real-time programs use it
    (OpenBLAS's workers spin after each call and take the core a peer process paces on; see
    docs/distributed.md), and so do executor workers (a BLAS sums in an order that depends on
    its thread count)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


@dataclass
class RunStats:
    """What ``run_diagram`` returns: the ``simulator`` (its context holds every log), the
    simulated end time [s], the wall time [s] of ``AdvanceTo`` and whether ``stop`` ended it."""

    simulator: Simulator
    simulated: float
    wall_time: float
    stopped: bool
    dense_output: object = None
    """With ``run_diagram(..., dense_output=True)``: the diagram's continuous state over the run
    as a cubic Hermite spline through every integrator step's end state and derivative
    (``scipy.interpolate.CubicHermiteSpline``; ``dense_output(times)`` is (len(times), n))."""

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.simulated / self.wall_time if self.wall_time > 0 else math.inf


class ProgressPrinter:
    """``progress`` callback for ``run_diagram``: one updating line on stderr, at most twice a
    wall-clock second, with the real-time factor; a newline when the run ends."""

    def __init__(self, label, stream=None):
        self.label, self.stream = label, sys.stderr if stream is None else stream
        self._start = self._last = time.perf_counter()

    def __call__(self, t, duration):
        now = time.perf_counter()
        done = t >= duration
        if done or now - self._last >= 0.5:
            self._last = now
            rate = t / (now - self._start) if now > self._start else 0.0
            print(
                f"\r  {self.label}: {t:6.1f} / {duration:.1f} s simulated ({rate:.1f} x real time)",
                end="\n" if done else "",
                file=self.stream,
                flush=True,
            )


class _StepRecorder:
    """A Simulator monitor: the time, continuous state and its derivative after every step."""

    def __init__(self, diagram):
        self.diagram, self.times, self.states, self.derivatives = diagram, [], [], []

    def __call__(self, context):
        t = context.get_time()
        if not self.times or t > self.times[-1]:
            self.times.append(t)
            self.states.append(context.get_continuous_state_vector().CopyToVector())
            self.derivatives.append(self.diagram.EvalTimeDerivatives(context).CopyToVector())
        return EventStatus.Succeeded()

    def spline(self):
        from scipy.interpolate import CubicHermiteSpline

        if len(self.times) < 2:
            raise ValueError("dense_output needs a run of at least one integrator step")
        return CubicHermiteSpline(
            np.array(self.times), np.array(self.states), np.array(self.derivatives)
        )


MAX_STEPS = 10**9
"""Most integrator steps (``duration / max_step_size``) or progress calls (``duration /
interval``) a run may need; more would run for days: refused, naming the setting."""

MIN_ACCURACY = 1e-12
"""Tightest ``SimulatorConfig.accuracy`` accepted (tighter ones shrink the steps to rounding)."""

MIN_REALTIME_RATE = 1e-3
"""Slowest ``target_realtime_rate`` accepted besides 0 (no pacing): a thousandth of real time."""


def check_simulator_config(
    config: SimulatorConfig, duration: float, name: str = "simulator_config"
) -> SimulatorConfig:
    """``config`` if a run of ``duration`` [s] with it ends in bounded time; ``ValueError``
    naming the field otherwise: a known integration scheme, finite positive steps and accuracy
    (at least ``MIN_ACCURACY``), at most ``MAX_STEPS`` steps, a real-time rate of 0 or at least
    ``MIN_REALTIME_RATE``."""
    from pydrake.systems.analysis import GetIntegrationSchemes

    if not isinstance(config, SimulatorConfig):
        raise ValueError(f"{name} must be a SimulatorConfig, got {type(config).__name__}")
    require_choice(f"{name}.integration_scheme", config.integration_scheme, GetIntegrationSchemes())
    require_positive(f"{name}.max_step_size", config.max_step_size)
    require(
        f"{name}.max_step_size",
        config.max_step_size,
        lambda h: duration / h <= MAX_STEPS,
        f"at least duration / {MAX_STEPS:.0e} = {duration / MAX_STEPS:.3g} s "
        f"for a {duration:g} s run",
    )
    require(
        f"{name}.accuracy",
        config.accuracy,
        lambda a: a >= MIN_ACCURACY,
        f"a finite number >= {MIN_ACCURACY:g}",
    )
    require(
        f"{name}.target_realtime_rate",
        config.target_realtime_rate,
        lambda r: r == 0 or r >= MIN_REALTIME_RATE,
        f"0 (no pacing) or a finite number >= {MIN_REALTIME_RATE:g}",
    )
    require(f"{name}.start_time", config.start_time, lambda t: True, "a finite number [s]")
    return config


def run_diagram(
    diagram: System,
    duration: float,
    simulator_config: Optional[SimulatorConfig] = None,
    *,
    set_initial: Optional[Callable[[System, Context], None]] = None,
    progress: Optional[Callable[[float, float], None]] = None,
    interval: float = 1.0,
    stop: Optional[Callable[[Simulator], bool]] = None,
    context: Optional[Context] = None,
    dense_output: bool = False,
) -> RunStats:
    """Simulate ``diagram`` from t = 0 to ``duration`` [s] with ``simulator_config`` (a Drake
    ``SimulatorConfig``, default Drake's) applied by ``ApplySimulatorConfig``.

    ``set_initial(diagram, context)`` edits the initial context before ``Initialize``;
    ``progress(t, duration)`` is called every ``interval`` simulated seconds and at the end;
    ``stop(simulator) -> bool`` is checked at the same times and ends the run early when True.
    ``context``: simulate this context from its time (default: a new one). ``dense_output``:
    record the continuous state and its derivative at every step (a Simulator monitor) and
    interpolate them (``RunStats.dense_output``): sampling that needs no periodic logger, whose
    publish events would each end an integrator step. (Drake's own ``StartDenseIntegration`` can
    abort the process in ``PiecewisePolynomial::ConcatenateInTime`` with radau3.) A run paced to
    the wall clock (``target_realtime_rate`` > 0) runs with ``one_blas_thread``. The diagram's
    bag recorders (``data.RosRecorder``) are closed when the run ends: a recorded diagram runs
    once. Returns ``RunStats``.
    """
    require_positive("duration", duration)
    require_positive("interval", interval)
    require(
        "interval",
        interval,
        lambda i: duration / i <= MAX_STEPS,
        f"at least duration / {MAX_STEPS:.0e}",
    )
    if simulator_config is not None:
        check_simulator_config(simulator_config, duration)
    simulator = Simulator(diagram) if context is None else Simulator(diagram, context)
    start_time = simulator.get_context().get_time()
    ApplySimulatorConfig(
        SimulatorConfig() if simulator_config is None else simulator_config, simulator
    )
    simulator.get_mutable_context().SetTime(start_time)  # ApplySimulatorConfig sets the time to 0
    if set_initial is not None:
        set_initial(diagram, simulator.get_mutable_context())
    from continuum_drake.data.run_recording import closing_recorders

    with (
        one_blas_thread() if simulator.get_target_realtime_rate() > 0 else contextlib.nullcontext(),
        closing_recorders(diagram),
    ):
        steps = _StepRecorder(diagram) if dense_output else None
        if steps is not None:
            simulator.set_monitor(steps)
        simulator.Initialize()
        start = time.perf_counter()
        t, stopped = simulator.get_context().get_time(), False
        while t < duration:
            t = min(duration, t + interval)
            simulator.AdvanceTo(t)
            if progress is not None:
                progress(t, duration)
            if stop is not None and stop(simulator):
                stopped = t < duration
                break
        wall = time.perf_counter() - start  # the recorders' closing is not the run's
    dense = None
    if steps is not None:
        simulator.clear_monitor()
        dense = steps.spline()
    if stopped and progress is not None:
        progress(duration, duration)
    return RunStats(simulator, t, wall, stopped, dense)
