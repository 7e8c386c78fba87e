"""The model-based controllers on the OctArm slave and the Tendril (docs/control.md):
``distal_step``, the proximal section's reaction to a distal step with and without
``ReactionCancelling``; ``sweep_tracking``, a swept arm's tracking and ``AdaptiveFeedforward``'s
estimates; the tip paths of both robots (``tip_path_tracking``, ``tendril_path_tracking``)."""

from dataclasses import dataclass, field, replace
from typing import Any, Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from continuum_drake.control_settings import LAWS
from continuum_drake.data.run_recording import AddRunRecorder
from continuum_drake.params import HANGING
from continuum_drake.pcc import PccModel
from continuum_drake.sensing.config import SensorConfig
from continuum_drake.simulation import run_diagram
from continuum_drake.slave import FEEDFORWARDS
from continuum_drake.teleop import (
    AddOctArmSlave,
    OctArmSlave,
    TeleopConfig,
    rest_command,
    slave_model,
)
from continuum_drake.tendons import AddTendrilSlave, TendrilConfig
from continuum_drake.validation import require_choice, require_fields, require_positive

STEP_TIME = 0.5
"""When the distal command steps [s]."""


def controlled(
    config: Optional[TeleopConfig],
    feedforward: str = "none",
    law: str = "pd",
    mass_scale: float = 1.0,
    stiffness_scale: float = 1.0,
) -> TeleopConfig:
    """``config`` (default: the OctArm without a surface) with the slave controller's
    ``feedforward`` (``FEEDFORWARDS``) and ``law`` (``LAWS``), its model's masses and
    stiffnesses ``mass_scale`` and ``stiffness_scale`` times the plant's."""
    require_choice("feedforward", feedforward, FEEDFORWARDS)
    require_choice("law", law, LAWS)
    base = TeleopConfig(surface=None) if config is None else config
    gains = replace(
        base.slave_controller,
        feedforward=feedforward,
        law=law,
        model_mass_scale=mass_scale,
        model_stiffness_scale=stiffness_scale,
    )
    return replace(base, slave_controller=gains)


def drive_slave(
    builder: DiagramBuilder, slave: OctArmSlave, trajectory: PiecewisePolynomial
) -> TrajectorySource:
    """Drive ``slave``'s controller (``AddOctArmSlave``) by ``trajectory`` (its section
    commands), always fresh (age 0); returns the ``TrajectorySource`` "command"."""
    source = builder.AddNamedSystem("command", TrajectorySource(trajectory))
    age = builder.AddNamedSystem("command_age", ConstantVectorSource([0.0]))
    builder.Connect(source.get_output_port(), slave.slave_controller.GetInputPort("command"))
    builder.Connect(age.get_output_port(0), slave.slave_controller.GetInputPort("command_age"))
    return source


def step_trajectory(before: np.ndarray, after: np.ndarray, duration: float) -> PiecewisePolynomial:
    """The command ``before`` until ``STEP_TIME`` [s], then ``after`` (held past ``duration``)."""
    end = max(duration, STEP_TIME) + 1.0
    return PiecewisePolynomial.ZeroOrderHold(
        [0.0, STEP_TIME, end], np.stack([before, after, after], axis=1)
    )


def distal_step(
    feedforward: str = "none",
    bend: float = 1.0,
    duration: float = 3.0,
    config: Optional[TeleopConfig] = None,
    mass_scale: float = 1.0,
    stiffness_scale: float = 1.0,
    law: str = "pd",
) -> dict[str, Any]:
    """The OctArm slave (``AddOctArmSlave``, no surface) holding its proximal section straight
    while the distal section's V command steps by ``bend`` [rad] at ``STEP_TIME`` (the slave
    controller's slew limit ramps it), with the slave controller's ``feedforward``
    (``FEEDFORWARDS``) and pressure ``law`` (``LAWS``), its model's masses and stiffnesses
    ``mass_scale`` and ``stiffness_scale`` times the plant's. Returns {"times" [s], "proximal"
    (T, 3) and "distal" (T, 3) section bends (U, V [rad], s [m]), "proximal_peak_rad": the
    largest |U|, |V| of the proximal section after the step, "distal_final_rad": the distal V
    at the end, "pressures" (T, 3N) [Pa], "real_time_factor"}."""
    require_positive("duration", duration)
    config = controlled(config, feedforward, law, mass_scale, stiffness_scale)
    model = slave_model(config)
    before = rest_command(model)
    after = before.copy()
    after[3 * (model.num_sections - 1) + 1] += bend
    builder = DiagramBuilder()
    slave = AddOctArmSlave(builder, config)
    drive_slave(builder, slave, step_trajectory(before, after, duration))
    AddRunRecorder(  # inside data.run_recording.recording_runs (a script's --bag)
        builder,
        f"distal_step_{law}_{feedforward}",
        model,
        slave.octarm.GetOutputPort("state"),
        {"pressures": slave.pressure_saturation.get_output_port(0)},
        {"pressures": ["Pa"] * 3 * model.num_sections},
    )
    bends = LogVectorOutput(slave.octarm.GetOutputPort("section_bends"), builder, 0.004)
    pressures = LogVectorOutput(slave.pressure_saturation.get_output_port(0), builder, 0.004)
    run = run_diagram(builder.Build(), duration, config.simulator_config)
    context = run.simulator.get_context()
    times = bends.FindLog(context).sample_times()
    data = bends.FindLog(context).data().T.reshape(len(times), model.num_sections, 3)
    after_step = times >= STEP_TIME
    proximal = data[:, 0, :]
    return {
        "times": times,
        "proximal": proximal,
        "distal": data[:, -1, :],
        "proximal_peak_rad": float(np.abs(proximal[after_step, :2]).max()),
        "distal_final_rad": float(data[-1, -1, 1]),
        "pressures": pressures.FindLog(context).data().T,
        "real_time_factor": run.real_time_factor,
    }


SWEEP_AMPLITUDE = 0.8
"""Bend amplitude of ``sweep_command`` [rad]."""
SWEEP_FREQUENCIES = (0.35, 0.55, 0.8)
"""Base frequencies of ``sweep_command``'s sections [Hz] (V runs at 1.3 times U's)."""


def sweep_command(model: PccModel, times: np.ndarray) -> np.ndarray:
    """(3N, T) section commands (U, V, s) sweeping every section: U_i = A sin(2 pi f_i t),
    V_i = A sin(2 pi 1.3 f_i t + i), s_i = L_i (1 + 0.03 sin(2 pi 0.9 f_i t)), A =
    ``SWEEP_AMPLITUDE``, f_i = ``SWEEP_FREQUENCIES`` (ramped in over the first second)."""
    ramp = np.clip(times, 0.0, 1.0)
    rows = []
    for i, sec in enumerate(model.sections):
        f = SWEEP_FREQUENCIES[i % len(SWEEP_FREQUENCIES)]
        w = 2 * np.pi * f * times
        rows += [
            ramp * SWEEP_AMPLITUDE * np.sin(w),
            ramp * SWEEP_AMPLITUDE * np.sin(1.3 * w + i),
            sec.length * (1.0 + 0.03 * ramp * np.sin(0.9 * w)),
        ]
    return np.array(rows)


def sweep_tracking(
    feedforward: str = "adaptive",
    duration: float = 20.0,
    mass_scale: float = 0.7,
    stiffness_scale: float = 1.0,
    config: Optional[TeleopConfig] = None,
    law: str = "pd",
) -> dict[str, Any]:
    """The OctArm slave (no surface) following ``sweep_command`` for ``duration`` [s] with the
    slave controller's pressure ``law`` (``LAWS``) and ``feedforward`` (``FEEDFORWARDS``), its
    model's masses ``mass_scale`` and stiffnesses ``stiffness_scale`` times the plant's (for
    "adaptive": its estimator's wrong start). Returns {"times" [s], "tracking_rms_rad": the RMS
    bend error over the last half, "pressures" (K, 3N) [Pa] at the controller's updates,
    "real_time_factor"}; with "adaptive" also "masses" (T, N) estimated [kg], "stiffness" (T, N)
    estimated stiffness over the plant's, "true_masses" (N) [kg], "mass_error" (T, N) and
    "stiffness_error" (T, N) relative, "fallback" (T), "correction" (T, 3N) [Pa]; with law
    "mpc" "solve_times" (K) [s] and "mpc_fallback" (K)."""
    require_positive("duration", duration)
    config = controlled(config, feedforward, law, mass_scale, stiffness_scale)
    gains = config.slave_controller
    model = slave_model(config)
    N = model.num_sections
    builder = DiagramBuilder()
    slave = AddOctArmSlave(builder, config)
    samples = np.arange(0.0, duration + 1.0, 0.01)
    command = drive_slave(
        builder, slave, PiecewisePolynomial.FirstOrderHold(samples, sweep_command(model, samples))
    )
    period = 0.02
    logged = {
        "bends": slave.octarm.GetOutputPort("section_bends"),
        "command": command.get_output_port(),
    }
    if feedforward == "adaptive":
        logged["estimates"] = slave.model_based.GetOutputPort("estimates")
        logged["fallback"] = slave.model_based.GetOutputPort("fallback")
        logged["correction"] = slave.model_based.GetOutputPort("pressure_correction")
    logs = {name: LogVectorOutput(port, builder, period) for name, port in logged.items()}
    every_update = {"pressures": slave.pressure_saturation.get_output_port(0)}
    if law == "mpc":
        every_update["solve_times"] = slave.model_based.GetOutputPort("solve_time")
        every_update["mpc_fallback"] = slave.model_based.GetOutputPort("fallback")
    logs.update(
        {
            name: LogVectorOutput(port, builder, 1.0 / gains.rate)
            for name, port in every_update.items()
        }
    )
    run = run_diagram(builder.Build(), duration, config.simulator_config)
    context = run.simulator.get_context()
    data = {name: log.FindLog(context).data().T for name, log in logs.items()}
    times = logs["bends"].FindLog(context).sample_times()
    late = times >= duration / 2
    bend_error = (data["command"] - data["bends"]).reshape(len(times), N, 3)[late, :, :2]
    result = {
        "times": times,
        "tracking_rms_rad": float(np.sqrt(np.mean(bend_error**2))),
        "pressures": data["pressures"],
        "real_time_factor": run.real_time_factor,
    }
    if law == "mpc":
        result.update(
            solve_times=data["solve_times"][:, 0], mpc_fallback=data["mpc_fallback"][:, 0]
        )
    if feedforward == "adaptive":
        true_masses = np.array([s.mass for s in model.sections])
        masses = data["estimates"][:, :N]
        stiffness = data["estimates"][:, N:] * stiffness_scale
        result.update(
            masses=masses,
            stiffness=stiffness,
            true_masses=true_masses,
            mass_error=np.abs(masses / true_masses - 1.0),
            stiffness_error=np.abs(stiffness - 1.0),
            fallback=data["fallback"][:, 0],
            correction=data["correction"],
        )
    return result


CONTROLLERS = {
    "pd": ("pd", "none"),
    "reaction_cancelling": ("pd", "reaction_cancelling"),
    "adaptive": ("pd", "adaptive"),
    "mpc": ("mpc", "none"),
}
"""The study's model-based rows: name -> (``SlaveControllerParams.law``, ``feedforward``)."""

CONDITIONS = ("nominal", "model_error", "sensor_noise")
"""How a row runs: the exact model on the plant's state; the controller's model
``MODEL_ERROR`` off the plant; or on the estimated state from the noisy sensors
(``sensing: estimated``)."""

MODEL_ERROR = (1.2, 0.8)
"""The controller's masses and stiffnesses over the plant's in the "model_error" condition."""

APPROACH_TIME = 4.0
"""From rest to the path's first point, then on round it [s]."""


def hanging_config(condition: str = "nominal") -> TeleopConfig:
    """The OctArm slave hanging as in 4.2.5 (no surface) under one of ``CONDITIONS``."""
    require_choice("condition", condition, CONDITIONS)
    sensing = "estimated" if condition == "sensor_noise" else "ground_truth"
    return TeleopConfig(surface=None, slave_gravity=list(HANGING), sensing=sensing)


def path_commands(model: PccModel, goals: np.ndarray) -> np.ndarray:
    """(G, 3N) section commands (U, V, s) whose constant-curvature tips reach ``goals`` (G x 3,
    base frame [m]) in order ((G, 2N) U, V for an inextensible model): least squares on the
    tip, each started from (and held near, weight 1e-2) the previous goal's, within the
    sections' length limits."""
    from scipy.optimize import least_squares

    width = 3 if model.extensible else 2
    lower = np.tile([-np.pi, -np.pi, 0.0][:width], model.num_sections)
    upper = -lower
    if model.extensible:
        for i, sec in enumerate(model.sections):
            lower[3 * i + 2], upper[3 * i + 2] = sec.s_min, sec.s_max
    previous = rest_command(model) if model.extensible else np.zeros(2 * model.num_sections)
    commands = []
    for goal in np.asarray(goals, dtype=float):
        start = previous.copy()

        def residual(b, goal=goal, start=start):
            tip = model.tip_position(model.constant_curvature(b))
            return np.concatenate([tip - goal, 1e-2 * (b - start)])

        previous = least_squares(residual, start, bounds=(lower, upper), xtol=1e-12).x
        commands.append(previous)
    return np.array(commands)


TENDRIL_PATHS = ("line", "circle")
"""The Tendril's paths (``tendril_path``)."""

TENDRIL_PATH_BEND = 0.2
"""Every section's bend on the Tendril's circle [rad] (its radius: the tip's offset there)."""


def tendril_path(model: PccModel, name: str) -> np.ndarray:
    """A Tendril path (base frame [m]): "circle", the tip circle of every section bent by
    ``TENDRIL_PATH_BEND`` towards a turning direction (25 points, closed); "line", that
    circle's diameter along x, there and back (17 points)."""
    require_choice("path", name, TENDRIL_PATHS)
    N = model.num_sections
    if name == "circle":
        angles = np.linspace(0.0, 2 * np.pi, 25)
        bends = [np.tile(TENDRIL_PATH_BEND * np.array([np.sin(a), np.cos(a)]), N) for a in angles]
        return np.array([model.tip_position(model.constant_curvature(b)) for b in bends])
    edge = model.tip_position(model.constant_curvature(np.tile([0.0, TENDRIL_PATH_BEND], N)))
    xs = np.linspace(edge[0], -edge[0], 9)
    xs = np.concatenate([xs, xs[-2::-1]])
    return np.column_stack([xs, np.zeros_like(xs), np.full_like(xs, edge[2])])


def _lap_commands(commands, lap_time, rest):
    """(times, values (T, n)): from ``rest`` to the first command over ``APPROACH_TIME``, then
    once round the commands in ``lap_time`` [s] (a periodic cubic spline)."""
    from scipy.interpolate import CubicSpline

    lap = np.linspace(0.0, lap_time, len(commands))
    spline = CubicSpline(lap, np.vstack([commands[:-1], commands[:1]]), bc_type="periodic")
    times = np.concatenate(
        [
            np.linspace(0.0, APPROACH_TIME, 41),
            APPROACH_TIME + np.linspace(0.0, lap_time, 20 * len(commands))[1:],
        ]
    )
    ramp = np.clip(times / (0.75 * APPROACH_TIME), 0.0, 1.0)[:, None]
    values = np.where(
        times[:, None] <= APPROACH_TIME,
        rest + ramp * (commands[0] - rest),
        spline(np.clip(times - APPROACH_TIME, 0.0, lap_time)),
    )
    return times, values


def _lap_result(times, tips, goals, effort, run, solve_log) -> dict[str, Any]:
    """A lap's figures: the tips' distance to the path polyline once on the lap, their RMS and
    worst, ``effort``, the real-time factor and, with a ``solve_log`` (the MPC's), its QP
    solve time's median and p99 [ms]."""
    errors = path_error(tips[times >= APPROACH_TIME], goals)
    result = {
        "times": times,
        "tips": tips,
        "path": goals,
        "errors": errors,
        "rms_m": float(np.sqrt(np.mean(errors**2))),
        "worst_m": float(errors.max()),
        "effort": effort,
        "real_time_factor": run.real_time_factor,
    }
    if solve_log is not None:
        context = run.simulator.get_context()
        solves = solve_log.FindLog(context).data()[0, 1:]  # the first sample precedes any solve
        result["solve_ms_p50"], result["solve_ms_p99"] = (
            float(1e3 * np.percentile(solves, q)) for q in (50, 99)
        )
    return result


TENDRIL_LOAD_CELLS = SensorConfig(enabled=True, rate=250.0, noise=0.05, quantization=0.01)
"""The Tendril's load cells in the "sensor_noise" condition [N] (a 40 N range)."""

TENDRIL_MOTOR_ENCODERS = SensorConfig(enabled=True, rate=250.0, noise=2e-6, quantization=1e-6)
"""Its motor encoders there [m]."""


def tendril_config(controller: str = "pd", condition: str = "nominal") -> TendrilConfig:
    """The Tendril slave (tension control) with one of ``CONTROLLERS`` under one of
    ``CONDITIONS``: the model-based controllers read the plant's state by name ("nominal",
    "model_error", where the controllers' model is ``MODEL_ERROR`` off), or, with
    "sensor_noise", the ``TendonStateEstimator``'s from noisy load cells and encoders
    (``TENDRIL_LOAD_CELLS``, ``TENDRIL_MOTOR_ENCODERS``), which every controller reads."""
    require_choice("controller", controller, tuple(CONTROLLERS))
    require_choice("condition", condition, CONDITIONS)
    law, feedforward = CONTROLLERS[controller]
    scales = MODEL_ERROR if condition == "model_error" else (1.0, 1.0)
    noisy = condition == "sensor_noise"
    return TendrilConfig(
        law=law,
        feedforward=feedforward,
        sensing="tendons" if noisy else "ground_truth",
        load_cells=TENDRIL_LOAD_CELLS if noisy else SensorConfig(),
        motor_encoders=TENDRIL_MOTOR_ENCODERS if noisy else SensorConfig(),
        model_mass_scale=scales[0],
        model_stiffness_scale=scales[1],
    )


def tendril_path_tracking(
    controller: str = "pd",
    path_name: str = "circle",
    lap_time: float = 20.0,
    condition: str = "nominal",
) -> dict[str, Any]:
    """The tendon-driven Tendril (``tendons.AddTendrilSlave``, tension control, 3 sections)
    driving its tip round a ``tendril_path`` with one of ``CONTROLLERS`` ("pd": its
    ``TendonController`` alone) under one of ``CONDITIONS`` (``tendril_config``). The path's
    bend commands (``path_commands``) as in ``tip_path_tracking``. Returns {"times" [s], "tips"
    (T, 3), "path" (G, 3) [m] (base frame), "errors" (T) [m] during the lap, "rms_m",
    "worst_m", "effort": the RMS tension over max_tension, "solve_ms_p50", "solve_ms_p99"
    (MPC), "real_time_factor"}."""
    require_positive("lap_time", lap_time)
    config = tendril_config(controller, condition)
    model = config.model()
    goals = tendril_path(model, path_name)
    commands = path_commands(model, goals)
    times, values = _lap_commands(commands, lap_time, np.zeros(commands.shape[1]))
    builder = DiagramBuilder()
    robot = AddTendrilSlave(builder, config)
    source = builder.AddNamedSystem(
        "command", TrajectorySource(PiecewisePolynomial.CubicShapePreserving(times, values.T))
    )
    builder.Connect(source.get_output_port(), robot.command_input())
    AddRunRecorder(
        builder,
        f"tendril_{controller}_{path_name}_{condition}",
        model,
        robot.plant.GetOutputPort("state"),
        {
            "command": source.get_output_port(),
            "tensions": robot.actuation.GetOutputPort("tensions"),
        },
        {"tensions": ["N"] * robot.actuation.GetOutputPort("tensions").size()},
    )
    rate = config.controller.rate
    tip_log = LogVectorOutput(robot.plant.GetOutputPort("tip_position"), builder, 0.02)
    tension_log = LogVectorOutput(robot.actuation.GetOutputPort("tensions"), builder, 1.0 / rate)
    solve_log = None
    if robot.predictive is not None:
        solve_log = LogVectorOutput(
            robot.predictive.GetOutputPort("solve_time"), builder, 1.0 / rate
        )
    run = run_diagram(builder.Build(), APPROACH_TIME + lap_time)
    context = run.simulator.get_context()
    t = tip_log.FindLog(context).sample_times()
    tensions = tension_log.FindLog(context).data().T
    effort = float(np.sqrt(np.mean((tensions / config.controller.max_tension) ** 2)))
    return _lap_result(t, tip_log.FindLog(context).data().T, goals, effort, run, solve_log)


def _drive_tendril(builder: DiagramBuilder, robot, trajectory) -> TrajectorySource:
    source = builder.AddNamedSystem("command", TrajectorySource(trajectory))
    builder.Connect(source.get_output_port(), robot.command_input())
    return source


def tendril_distal_step(
    controller: str = "pd",
    bend: float = 0.6,
    duration: float = 3.0,
    condition: str = "nominal",
) -> dict[str, Any]:
    """Experiment 1 on the Tendril: its proximal section held straight while the distal
    section's V command steps by ``bend`` [rad] at ``STEP_TIME``, with one of ``CONTROLLERS``
    under one of ``CONDITIONS`` (``tendril_config``). Returns {"times" [s], "proximal" (T, 2)
    and "distal" (T, 2) section bends [rad], "proximal_peak_rad": the largest |U|, |V| of the
    proximal section after the step, "distal_final_rad", "tensions" (T, tendons) [N],
    "real_time_factor"}."""
    require_positive("duration", duration)
    require_positive("bend", bend)
    config = tendril_config(controller, condition)
    model = config.model()
    N = model.num_sections
    before = np.zeros(2 * N)
    after = before.copy()
    after[2 * N - 1] = bend
    builder = DiagramBuilder()
    robot = AddTendrilSlave(builder, config)
    _drive_tendril(builder, robot, step_trajectory(before, after, duration))
    tensions = robot.actuation.GetOutputPort("tensions")
    AddRunRecorder(
        builder,
        f"tendril_distal_step_{controller}_{condition}",
        model,
        robot.plant.GetOutputPort("state"),
        {"tensions": tensions},
        {"tensions": ["N"] * tensions.size()},
    )
    bends = LogVectorOutput(robot.plant.GetOutputPort("section_bends"), builder, 0.004)
    tension_log = LogVectorOutput(tensions, builder, 0.004)
    run = run_diagram(builder.Build(), duration)
    context = run.simulator.get_context()
    times = bends.FindLog(context).sample_times()
    data = bends.FindLog(context).data().T.reshape(len(times), N, 2)
    proximal = data[:, 0, :]
    return {
        "times": times,
        "proximal": proximal,
        "distal": data[:, -1, :],
        "proximal_peak_rad": float(np.abs(proximal[times >= STEP_TIME]).max()),
        "distal_final_rad": float(data[-1, -1, 1]),
        "tensions": tension_log.FindLog(context).data().T,
        "real_time_factor": run.real_time_factor,
    }


def tendril_sweep_estimates(
    duration: float = 20.0,
    mass_scale: float = 0.7,
    stiffness_scale: float = 1.0,
    condition: str = "nominal",
) -> dict[str, Any]:
    """The Tendril following ``sweep_command``'s bends (U, V) for ``duration`` [s] with the
    ``AdaptiveFeedforward`` of its tensions, its model's masses ``mass_scale`` and stiffnesses
    ``stiffness_scale`` times the plant's at the start, under "nominal" (the plant's state) or
    "sensor_noise" (the ``TendonStateEstimator``'s from noisy sensors). Returns {"times" [s],
    "mass_error" (T, N) and "stiffness_error" (T, N) relative to the plant's, "fallback" (T),
    "real_time_factor"}."""
    require_positive("duration", duration)
    require_choice("condition", condition, ("nominal", "sensor_noise"))
    config = replace(
        tendril_config("adaptive", condition),
        model_mass_scale=mass_scale,
        model_stiffness_scale=stiffness_scale,
    )
    model = config.model()
    N = model.num_sections
    samples = np.arange(0.0, duration + 1.0, 0.01)
    bends = sweep_command(model, samples).reshape(N, 3, -1)[:, :2].reshape(2 * N, -1)
    builder = DiagramBuilder()
    robot = AddTendrilSlave(builder, config)
    _drive_tendril(builder, robot, PiecewisePolynomial.FirstOrderHold(samples, bends))
    estimates = LogVectorOutput(robot.model_based.GetOutputPort("estimates"), builder, 0.02)
    fallback = LogVectorOutput(robot.model_based.GetOutputPort("fallback"), builder, 0.02)
    run = run_diagram(builder.Build(), duration)
    context = run.simulator.get_context()
    data = estimates.FindLog(context).data().T
    true_masses = np.array([s.mass for s in model.sections])
    return {
        "times": estimates.FindLog(context).sample_times(),
        "mass_error": np.abs(data[:, :N] / true_masses - 1.0),
        "stiffness_error": np.abs(data[:, N:] * stiffness_scale - 1.0),
        "fallback": fallback.FindLog(context).data()[0],
        "real_time_factor": run.real_time_factor,
    }


def path_error(tips: np.ndarray, path_points: np.ndarray) -> np.ndarray:
    """Distance [m] from each tip (T x 3) to the polyline through ``path_points`` (G x 3)."""
    a, b = path_points[:-1], path_points[1:]
    ab = b - a
    t = np.einsum("tgk,gk->tg", tips[:, None, :] - a[None], ab) / np.maximum(
        np.einsum("gk,gk->g", ab, ab), 1e-300
    )
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(tips[:, None, :] - closest, axis=2).min(axis=1)


def tip_path_tracking(
    controller: str = "pd",
    path_name: str = "lemniscate",
    lap_time: float = 20.0,
    condition: str = "nominal",
) -> dict[str, Any]:
    """The hanging OctArm slave driving its tip round a 4.2.5 path (``kmf_tracking.path``,
    camera frame) with one of ``CONTROLLERS`` under one of ``CONDITIONS``: the path's section
    commands (``path_commands``) from rest to the first point over ``APPROACH_TIME`` [s], then
    round the path once in ``lap_time`` [s] (a periodic cubic spline), through the slave
    controller's command port. Returns {"times" [s], "tips" (T, 3) and "path" (G, 3) [m] in the
    camera frame, "errors" (T) [m] to the path polyline during the lap, "rms_m", "worst_m",
    "effort": the RMS of (p - p_rest) / p_max, "solve_ms_p50", "solve_ms_p99" (law "mpc"),
    "real_time_factor"}."""

    from continuum_drake.experiments.kmf_tracking import path as kmf_path
    from continuum_drake.perception import KMF_CAMERA

    require_choice("controller", controller, tuple(CONTROLLERS))
    require_positive("lap_time", lap_time)
    law, feedforward = CONTROLLERS[controller]
    scales = MODEL_ERROR if condition == "model_error" else (1.0, 1.0)
    config = controlled(hanging_config(condition), feedforward, law, *scales)
    gains = config.slave_controller
    model = slave_model(config)
    goals = kmf_path(path_name)
    X_BC = KMF_CAMERA
    commands = path_commands(model, np.array([X_BC.multiply(g) for g in goals]))
    times, values = _lap_commands(commands, lap_time, rest_command(model))
    builder = DiagramBuilder()
    slave = AddOctArmSlave(builder, config)
    source = drive_slave(builder, slave, PiecewisePolynomial.CubicShapePreserving(times, values.T))
    AddRunRecorder(  # inside data.run_recording.recording_runs (a script's --bag)
        builder,
        f"model_based_{controller}_{path_name}_{condition}",
        model,
        slave.octarm.GetOutputPort("state"),
        {
            "command": source.get_output_port(),
            "pressures": slave.pressure_saturation.get_output_port(0),
        },
        {"pressures": ["Pa"] * 3 * model.num_sections},
    )
    tip_log = LogVectorOutput(slave.octarm.GetOutputPort("tip_position"), builder, 0.02)
    pressure_log = LogVectorOutput(
        slave.pressure_saturation.get_output_port(0), builder, 1.0 / gains.rate
    )
    solve_log = None
    if law == "mpc":
        solve_log = LogVectorOutput(
            slave.model_based.GetOutputPort("solve_time"), builder, 1.0 / gains.rate
        )
    run = run_diagram(builder.Build(), APPROACH_TIME + lap_time, config.simulator_config)
    context = run.simulator.get_context()
    t = tip_log.FindLog(context).sample_times()
    X_CB = X_BC.inverse()
    tips = np.array([X_CB.multiply(p) for p in tip_log.FindLog(context).data().T])
    p = pressure_log.FindLog(context).data().T
    effort = float(np.sqrt(np.mean(((p - config.muscles.p_rest) / config.muscles.p_max) ** 2)))
    return _lap_result(t, tips, goals, effort, run, solve_log)


def kmf_path_tracking(
    path_name: str = "lemniscate",
    mapping: str = "3dof",
    duration: float = 1500.0,
    camera: str = "ideal",
    seed: int = 0,
    condition: str = "nominal",
) -> dict[str, Any]:
    """KMF (4.2) on the same path (``kmf_tracking.run_kmf``, ``camera``): the plant's tip and
    its distance to the path polyline from the first goal reached to the last (or the end).
    Under ``condition`` "sensor_noise" KMF reads the state estimator's tip from the noisy
    sensors (``KmfConfig.sensing: estimated``) instead of the camera; it has no model for
    "model_error" to change.
    Returns {"times" [s], "tips" (T, 3) and "path" (G, 3) [m], camera frame, "errors" (T) [m],
    "rms_m", "worst_m", "goals_reached", "simulated_s"}."""
    from continuum_drake.experiments.kmf_tracking import path as kmf_path
    from continuum_drake.experiments.kmf_tracking import run_kmf
    from continuum_drake.kmf import KmfParams

    require_choice("condition", condition, ("nominal", "sensor_noise"))
    goals = kmf_path(path_name)
    sensing = "estimated" if condition == "sensor_noise" else "ground_truth"
    run = run_kmf(mapping, goals, duration, KmfParams(seed=seed), camera=camera, sensing=sensing)
    result = _kmf_path_result(run.times, run.goal_index, run.true_tip, goals, path_name, duration)
    return {**result, "simulated_s": float(run.times[-1]) if len(run.times) else 0.0}


def _kmf_path_result(times, index, tips, goals, path_name, duration) -> dict[str, Any]:
    """The tip's distance to the path polyline from the first goal reached to the last (or the
    end) of a KMF run."""
    reached = int(index.max()) if len(index) else 0
    if reached < 1:
        raise RuntimeError(f"KMF reached no goal of the {path_name} in {duration:g} s")
    first = int(np.argmax(index >= 1))
    last = int(np.argmax(index >= len(goals))) if reached >= len(goals) else len(index)
    last = max(last, first + 1)
    errors = path_error(tips[first:last], goals)
    return {
        "times": times[first:last],
        "tips": tips[first:last],
        "path": goals,
        "errors": errors,
        "rms_m": float(np.sqrt(np.mean(errors**2))),
        "worst_m": float(errors.max()),
        "goals_reached": reached,
    }


TENDRIL_TRACKER = SensorConfig(enabled=True, rate=250.0, noise=0.002)
"""The Tendril's tip tracker in the "sensor_noise" condition [m] (the OctArm's marker noise)."""


def tendril_kmf_path_tracking(
    path_name: str = "circle", duration: float = 600.0, seed: int = 0, condition: str = "nominal"
) -> dict[str, Any]:
    """KMF (4.2) driving the Tendril's tip along a ``tendril_path``: the plant's tip position
    (base frame, an ideal tracker) is KMF's task and its goals are the path's points; the
    primitives (U, V rates per section) move the motors (``kmf.tendril_inspection``'s
    ``TendonPrimitiveIntegrator``, displacement control, its KMF settings with ``seed``); under
    ``condition`` "sensor_noise" the tracker is ``TENDRIL_TRACKER`` (a ``SampledSensor``).
    Runs until every goal is reached or ``duration`` [s]. Returns ``kmf_path_tracking``'s
    keys, base frame (the errors of the plant's own tip)."""
    from continuum_drake.kmf import KmfController
    from continuum_drake.kmf.tendril_inspection import (
        TendonPrimitiveIntegrator,
        TendrilInspectionConfig,
    )
    from continuum_drake.sensing.sampled import SampledSensor
    from continuum_drake.tendons import AddTendril

    require_positive("duration", duration)
    require_choice("condition", condition, ("nominal", "sensor_noise"))
    inspection = TendrilInspectionConfig()
    config = inspection.tendril
    builder = DiagramBuilder()
    robot = AddTendril(builder, config)
    goals = tendril_path(robot.model, path_name)
    integrator = builder.AddNamedSystem(
        "primitive_integrator",
        TendonPrimitiveIntegrator(
            robot.actuation.geometry, period=config.time_step or 0.004, pretension=0.5
        ),
    )
    kmf = builder.AddNamedSystem(
        "kmf",
        KmfController(2 * robot.model.num_sections, goals, replace(inspection.params, seed=seed)),
    )
    tip = robot.plant.GetOutputPort("tip_position")
    builder.Connect(kmf.GetOutputPort("primitive"), integrator.GetInputPort("primitive"))
    builder.Connect(integrator.GetOutputPort("motor_positions"), robot.command_input())
    read = tip
    if condition == "sensor_noise":
        tracker = builder.AddNamedSystem("tracker", SampledSensor(3, TENDRIL_TRACKER, seed))
        builder.Connect(tip, tracker.get_input_port(0))
        read = tracker.GetOutputPort("measurement")
    builder.Connect(read, kmf.GetInputPort("tip_position"))
    AddRunRecorder(
        builder,
        f"tendril_kmf_{path_name}_{condition}",
        robot.model,
        robot.plant.GetOutputPort("state"),
        {"goal_index": kmf.GetOutputPort("goal_index")},
        {},
    )
    tip_log = LogVectorOutput(tip, builder, 0.02)
    goal_log = LogVectorOutput(kmf.GetOutputPort("goal_index"), builder, 0.02)

    def done(simulator):
        context = kmf.GetMyContextFromRoot(simulator.get_context())
        return kmf.GetOutputPort("goal_index").Eval(context)[0] >= len(goals)

    run = run_diagram(builder.Build(), duration, stop=done, interval=5.0)
    context = run.simulator.get_context()
    times = tip_log.FindLog(context).sample_times()
    index = goal_log.FindLog(context).data()[0]
    result = _kmf_path_result(
        times, index, tip_log.FindLog(context).data().T, goals, path_name, duration
    )
    return {**result, "simulated_s": float(times[-1]) if len(times) else 0.0}


@dataclass
class ModelBasedControlStudy:
    """Settings of ``diagrams/model_based_control.py``: which controllers, conditions and paths
    it runs side by side."""

    controllers: list[str] = field(default_factory=lambda: list(CONTROLLERS))
    """Rows (``CONTROLLERS``); KMF is always a row of the path table."""
    conditions: list[str] = field(default_factory=lambda: list(CONDITIONS))
    """How each row runs (``CONDITIONS``)."""
    paths: list[str] = field(default_factory=lambda: ["line", "lemniscate"])
    """The 4.2.5 paths (``kmf_tracking.PATHS``)."""
    tendril_paths: list[str] = field(default_factory=lambda: list(TENDRIL_PATHS))
    """The Tendril's paths (``TENDRIL_PATHS``), under KMF and every controller and condition."""
    lap_time: float = 20.0
    """Time once round an OctArm path [s]."""
    tendril_lap_time: float = 20.0
    """Time once round a Tendril path [s] (the soft Tendril follows a 6 s lap under neither
    controller)."""
    kmf_duration: float = 1500.0
    """KMF's time limit on a path [s] (simulated)."""
    tendril_kmf_duration: float = 2000.0
    """KMF's time limit on a Tendril path [s] (simulated; it runs about 16 times real time)."""
    step_bend: float = 1.0
    """The distal V step of experiment 1 [rad]."""
    tendril_step_bend: float = 0.6
    """The Tendril's distal V step [rad]."""
    step_duration: float = 3.0
    """Its run length [s]."""
    quick: bool = False
    """A short run (the tests' and ``--quick``)."""

    def __post_init__(self) -> None:
        from continuum_drake.experiments.kmf_tracking import PATHS

        require_fields(self)
        for name, values, choices in (
            ("controllers", self.controllers, tuple(CONTROLLERS)),
            ("conditions", self.conditions, CONDITIONS),
            ("paths", self.paths, PATHS),
            ("tendril_paths", self.tendril_paths, TENDRIL_PATHS),
        ):
            if not values:
                raise ValueError(f"{name} must name at least one of {choices}")
            for value in values:
                require_choice(name, value, choices)
        names = ("lap_time", "tendril_lap_time", "kmf_duration", "tendril_kmf_duration")
        for name in (*names, "step_duration"):
            require_positive(name, getattr(self, name))
        require_positive("step_bend", self.step_bend)
        require_positive("tendril_step_bend", self.tendril_step_bend)

    @classmethod
    def quick_study(cls) -> "ModelBasedControlStudy":
        """Every controller with the exact model on the lemniscate in 6 s laps (the Tendril: the
        circle in 10 s), KMF for 60 s (on the Tendril 300 s)."""
        return cls(
            conditions=["nominal"],
            paths=["lemniscate"],
            tendril_paths=["circle"],
            lap_time=6.0,
            tendril_lap_time=10.0,
            kmf_duration=60.0,
            tendril_kmf_duration=300.0,
            step_duration=1.5,
            quick=True,
        )


def step_under(controller: str, condition: str, study: ModelBasedControlStudy) -> dict[str, Any]:
    """``distal_step`` (experiment 1, the arm on its table) with one of ``CONTROLLERS`` under one
    of ``CONDITIONS``."""
    law, feedforward = CONTROLLERS[controller]
    scales = MODEL_ERROR if condition == "model_error" else (1.0, 1.0)
    sensing = "estimated" if condition == "sensor_noise" else "ground_truth"
    return distal_step(
        feedforward,
        study.step_bend,
        study.step_duration,
        TeleopConfig(surface=None, sensing=sensing),
        scales[0],
        scales[1],
        law,
    )


__all__ = [
    "APPROACH_TIME",
    "controlled",
    "drive_slave",
    "CONDITIONS",
    "CONTROLLERS",
    "MODEL_ERROR",
    "ModelBasedControlStudy",
    "hanging_config",
    "kmf_path_tracking",
    "path_commands",
    "path_error",
    "step_under",
    "tip_path_tracking",
    "TENDRIL_PATHS",
    "TENDRIL_PATH_BEND",
    "TENDRIL_LOAD_CELLS",
    "TENDRIL_MOTOR_ENCODERS",
    "TENDRIL_TRACKER",
    "tendril_config",
    "tendril_distal_step",
    "tendril_kmf_path_tracking",
    "tendril_sweep_estimates",
    "tendril_path",
    "tendril_path_tracking",
    "STEP_TIME",
    "step_trajectory",
    "SWEEP_AMPLITUDE",
    "SWEEP_FREQUENCIES",
    "distal_step",
    "sweep_command",
    "sweep_tracking",
]
