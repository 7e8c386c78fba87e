"""The nonlinear check of ``continuum_drake.analysis.model_mediated``, as for the direct scheme
(``analysis.validate_point``): small perturbations about a settled press, in experiment 3's
model-mediated loop, at drift gains below and above the linear model's critical one.

The operator presses the master's distal section into the obstacle (``press_config``). The check
has three phases, each a run of the same loop, continued from the previous one's state:

1. the press settles without drift correction (``settle_press``); the slave's contact point
   (kappa and tau) is measured on the nonlinear slave at the command it then holds;
2. the drift correction comes in at a quarter of the critical gain, its tolerance just below the
   slave's shortfall, so it stays engaged, and the press settles again;
3. per tested gain g (``perturbation_check``): the tolerance is set so that the correction is
   unchanged at the switch (the operating point stays put), the master's distal bend is
   perturbed by ``PERTURBATION``, and the deviation's envelope growth rate is compared with the
   linear model's sigma (the largest displayed force is reported: it stays far below the lifted
   limit).

The check sees the loop the linear model describes, so the limits that model lacks are lifted:
the encoder is not quantized, the offset moves at up to 100 rad/s, and the force (1000 N) and drift
(1 rad) limits lie far above what the runs reach (``max_cable_force_N`` reports the force).
"""

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Optional

import numpy as np
from numpy.typing import ArrayLike
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from continuum_drake.analysis import envelope, linear_response, measured_growth_rate
from continuum_drake.analysis.model_mediated import (
    ContactPoint,
    critical_drift_gain,
    linearize_model_mediated,
    measure_contact_point,
)
from continuum_drake.experiments.teleoperation import DISTAL, experiment_config
from continuum_drake.network import LinkParams
from continuum_drake.params import HAPTIC_RATE
from continuum_drake.simulation import run_diagram
from continuum_drake.teleop import MakeTeleoperation, SweepIntent, slave_model
from continuum_drake.teleop.config import TeleopConfig
from continuum_drake.teleop.recording import AddTeleoperationRunRecorder
from continuum_drake.teleop.simulate import run_label
from continuum_drake.validation import require, require_fields, require_instance, require_positive


@dataclass
class MmtStabilityStudy:
    """The runs of ``diagrams/mmt_stability.py`` (defaults: the full study)."""

    delays: list[float] = field(default_factory=lambda: [0.1, 0.5, 2.0])
    """One-way delays [s] of the map and of the nonlinear check."""
    rates: list[float] = field(default_factory=lambda: [HAPTIC_RATE / t for t in (192, 96, 48, 24)])
    """Model-update (link) rates [Hz]: whole haptic periods around the dissertation's 26 Hz."""
    check_delays: list[float] = field(default_factory=lambda: [0.1, 0.5, 2.0])
    """Delays [s] of the nonlinear check (each a settled press and two perturbations)."""
    check_duration: Optional[float] = None
    """Length of each perturbation run [s] (None: 16 s or six round trips)."""
    quick: bool = False

    def __post_init__(self) -> None:
        require_fields(self)
        for name in ("delays", "rates", "check_delays"):
            values = getattr(self, name)
            if not values:
                raise ValueError(f"{name} must hold at least one value")
            for k, value in enumerate(values):
                require(
                    f"{name}[{k}]",
                    value,
                    lambda x: x > 0 if name == "rates" else x >= 0,
                    "a finite number > 0 [Hz]" if name == "rates" else "a finite number >= 0 [s]",
                )
        if self.check_duration is not None:
            require_positive("check_duration", self.check_duration)

    @classmethod
    def quick_study(cls) -> "MmtStabilityStudy":
        """The map at 26 Hz only; the nonlinear check at 0.5 s, 8 s long."""
        return cls(rates=[HAPTIC_RATE / 96], check_delays=[0.5], check_duration=8.0, quick=True)


PRESS_BEND = 0.27
"""How far the operator bends the master's distal section towards +v, into the obstacle [rad]."""
LINK_TICKS = 96
"""Model updates every 96 haptic ticks (26.04 Hz)."""
PERTURBATION = 3e-4
"""The master's distal v is displaced by this much [rad] when the tested gain comes in."""
LINEAR_RANGE = 10.0
"""The growth rate is fitted while the deviation's envelope stays below this many perturbations
(above, the loop leaves the linear range) and above ``NOISE_FLOOR`` perturbations."""
NOISE_FLOOR = 0.01
"""Below this many perturbations the envelope nears the integrator's noise."""
SETTLING_GAIN = 0.25
"""Phase 2's drift gain, as a fraction of the critical one."""
ENGAGED_MARGIN = 0.03
"""Phase 2's tolerance lies this far [rad] below the slave's settled shortfall."""


def press_config(
    delay: float,
    drift_gain: Optional[float] = None,
    duration: float = 16.0,
    rate: float = HAPTIC_RATE / LINK_TICKS,
    lifted: bool = True,
) -> TeleopConfig:
    """Experiment 3 over the model-mediated channel, the operator pressing the distal section
    ``PRESS_BEND`` towards the obstacle from 0.5 s; links at ``rate`` with ``delay`` rounded to
    whole haptic periods; with ``lifted`` the limits the linear model lacks are lifted."""
    h = 1.0 / HAPTIC_RATE
    delay = round(delay / h) * h
    base = experiment_config("unknown_obstacle", delay, duration=duration, channel="model_mediated")
    renderer = base.channel.model_renderer
    if drift_gain is not None:
        renderer = replace(renderer, drift_gain=drift_gain)
    if lifted:
        renderer = replace(
            renderer, drift_tolerance=0.0, offset_rate=100.0, force_limit=1000.0, drift_limit=1.0
        )
        base = replace(base, quantize_encoder=False)
    return replace(
        base,
        intent=SweepIntent(DISTAL, theta=PRESS_BEND, period=1e9, start=0.5, ramp=1.0),
        channel=replace(base.channel, model_renderer=renderer),
        master_to_slave=LinkParams(rate=rate, delay=delay, seed=0),
        slave_to_master=LinkParams(rate=rate, delay=delay, seed=1),
    )


def with_renderer(config: TeleopConfig, **changes: Any) -> TeleopConfig:
    """``config`` (model-mediated) with ``changes`` to its channel's ``model_renderer``."""
    channel = config.channel
    return replace(
        config, channel=replace(channel, model_renderer=replace(channel.model_renderer, **changes))
    )


@dataclass
class LoopRun:
    """One phase: the loop (``MakeTeleoperation``), its context at the end, and the master
    configuration (T, 3N) and displayed cable forces (T, 3N) [N] at ``times`` [s]; the
    ``simulator`` owns the context."""

    loop: object
    context: object
    times: np.ndarray
    master: np.ndarray
    cable_forces: np.ndarray
    simulator: object

    def evaluate(self, system_name: str, port_name: str) -> np.ndarray:
        """The value of input or output port ``port_name`` of subsystem ``system_name`` at the
        end."""
        system = self.loop.GetSubsystemByName(system_name)
        context = self.loop.GetSubsystemContext(system, self.context)
        port = (
            system.GetInputPort(port_name)
            if system.HasInputPort(port_name)
            else system.GetOutputPort(port_name)
        )
        return np.array(port.Eval(context))


def run_loop(
    config: TeleopConfig,
    duration: float,
    start: Optional[LoopRun] = None,
    perturbation: Optional[ArrayLike] = None,
    log_period: float = 0.01,
) -> LoopRun:
    """Run ``MakeTeleoperation(config)`` with ``config.simulator_config`` for ``duration`` [s],
    from t = 0 or from the end of the ``LoopRun`` ``start`` (same loop structure), with the
    master's configuration offset by ``perturbation`` (3N) at the start. Returns a ``LoopRun``."""
    require_instance("config", config, TeleopConfig)
    require_positive("duration", duration)
    builder = DiagramBuilder()
    loop = builder.AddNamedSystem("teleoperation", MakeTeleoperation(config))
    loggers = [
        LogVectorOutput(loop.GetOutputPort(name), builder, log_period)
        for name in ("master_configuration", "cable_forces")
    ]
    # inside data.run_recording.recording_runs (a script's --bag)
    AddTeleoperationRunRecorder(builder, loop, slave_model(config), run_label(config))
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    context = loop.GetMyMutableContextFromRoot(root)
    if start is not None:
        root.SetTime(start.context.get_time())
        context.SetStateAndParametersFrom(start.context)
    if perturbation is not None:
        device = loop.GetSubsystemByName("haptoct_device")
        device_context = loop.GetMutableSubsystemContext(device, context)
        device.set_configuration(
            device_context,
            device.GetOutputPort("configuration").Eval(device_context)
            + np.asarray(perturbation, dtype=float),
        )
    run = run_diagram(
        diagram,
        root.get_time() + duration,
        config.simulator_config,
        context=root,
        interval=duration,
    )
    end = run.simulator.get_context()
    master, forces = (logger.FindLog(end) for logger in loggers)
    return LoopRun(
        loop,
        loop.GetMyContextFromRoot(end),
        master.sample_times(),
        master.data().T,
        forces.data().T,
        run.simulator,
    )


@dataclass
class SettledPress:
    """The end of phase 2 (``settle_press``): the ``run`` to continue from, its ``config``, the
    measured ``point``, the ``critical`` drift gain, and the drift gain and tolerance [rad]
    in force with the slave's shortfall ``lag`` [rad] along the normal."""

    run: LoopRun
    config: TeleopConfig
    point: ContactPoint
    critical: float
    gain: float
    tolerance: float
    lag: float


def _shortfall(run):
    """The slave's shortfall along +v as the renderer last received it [rad]."""
    return float(run.evaluate("model_renderer", "slave_error")[1])


def settle_press(delay: float, settle: Optional[float] = None) -> SettledPress:
    """Phases 1 and 2 of the check at ``delay`` [s], ``settle`` [s] each (default: 8 s or four
    round trips); returns ``SettledPress``."""
    settle = max(8.0, 8.0 * delay) if settle is None else settle
    require_positive("settle", settle)
    config = press_config(delay, 0.0)
    pressed = run_loop(config, settle)
    command = pressed.evaluate("slave_controller", "command")
    point = measure_contact_point(config, command, delta=0.005)
    critical = critical_drift_gain(config, point, high=1000.0)
    gain, tolerance = SETTLING_GAIN * critical, max(0.0, _shortfall(pressed) - ENGAGED_MARGIN)
    config = with_renderer(config, drift_gain=gain, drift_tolerance=tolerance)
    settled = run_loop(config, settle, start=pressed)
    return SettledPress(settled, config, point, critical, gain, tolerance, _shortfall(settled))


def perturbation_check(
    press: SettledPress,
    factor: float,
    duration: Optional[float] = None,
    perturbation: float = PERTURBATION,
) -> dict[str, Any]:
    """Phase 3: from ``press`` (``SettledPress``), the drift gain ``factor`` times the critical
    one, the master perturbed; the envelope (windows of one round trip, at least 0.25 s) growth
    rates of the linear model and of the nonlinear loop over ``duration`` [s] (default: 16 s or
    six round trips), each fitted up to the first window outside ``LINEAR_RANGE`` or
    ``NOISE_FLOOR``. Returns a dict (the keys of ``analysis.validate_point``, plus factor,
    drift_gain, window_s, fit_stop_s and max_cable_force_N, the largest displayed force)."""
    require_instance("press", press, SettledPress)
    require_positive("factor", factor)
    require_positive("perturbation", perturbation)
    window = max(0.25, 2.0 * press.config.master_to_slave.delay)
    duration = max(16.0, 6.0 * window) if duration is None else duration
    require(
        "duration",
        duration,
        lambda x: x >= 3.0 * window,
        f"at least three windows ({3 * window:g} s)",
    )
    gain = factor * press.critical
    # The same correction g (lag - tolerance) at the switch: the operating point stays put.
    tolerance = press.lag - press.gain * (press.lag - press.tolerance) / gain
    if tolerance < 0:
        raise ValueError(
            f"factor {factor} is too small: no tolerance keeps the settled correction "
            f"(it needs a drift gain of at least "
            f"{press.gain * (press.lag - press.tolerance) / press.lag:.3g})"
        )
    config = with_renderer(press.config, drift_gain=gain, drift_tolerance=tolerance)
    offset = np.zeros(press.run.master.shape[1])
    offset[3 * DISTAL + 1] = perturbation
    reference = press.run.master[-1]
    run = run_loop(config, duration, start=press.run, perturbation=offset)
    times = run.times - run.times[0]
    deviation = np.abs(run.master - reference).max(axis=1)
    linear = linearize_model_mediated(config, press.point, gain)
    t_lin, d_lin = linear_response(linear, offset, duration)
    sigma = linear.growth_rate()

    def rate(t, d):  # fitted over the windows before the first outside LINEAR_RANGE
        centres, peaks = envelope(t, d, window)
        outside = np.flatnonzero(
            (peaks > LINEAR_RANGE * perturbation) | (peaks < NOISE_FLOOR * perturbation)
        )
        inside = outside[0] if outside.size else len(peaks)
        if inside < 3:
            raise ValueError(
                f"the deviation leaves the linear range within {inside} window(s) of {window:g} s"
            )
        stop = centres[inside - 1]
        return measured_growth_rate(t, d, 0.0, stop, window), float(stop)

    measured, stop = rate(times, deviation)
    return {
        "factor": factor,
        "drift_gain": gain,
        "window_s": window,
        "fit_stop_s": stop,
        "sigma_linear": sigma,
        "max_cable_force_N": float(run.cable_forces.max()),
        "envelope_rate_linear": rate(t_lin, d_lin)[0],
        "envelope_rate_nonlinear": measured,
        "stable_linear": sigma < 0,
        "stable_nonlinear": measured < 0,
        "times": times,
        "deviation_nonlinear": deviation,
        "deviation_linear": d_lin[: len(times)],
    }


def check_around_critical(
    delay: float,
    factors: Sequence[float] = (0.5, 2.0),
    duration: Optional[float] = None,
    settle: Optional[float] = None,
) -> tuple[SettledPress, list[dict[str, Any]]]:
    """``settle_press`` at ``delay`` and ``perturbation_check`` at each of ``factors``; returns
    (``SettledPress``, [check dicts])."""
    press = settle_press(delay, settle)
    return press, [perturbation_check(press, factor, duration) for factor in factors]
