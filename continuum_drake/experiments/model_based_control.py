"""The model-based controllers on the OctArm slave (docs/control.md): ``distal_step``, the
proximal section's reaction to a distal step with and without ``ReactionCancelling``;
``sweep_tracking``, a swept arm's tracking and ``AdaptiveFeedforward``'s estimates."""

from dataclasses import replace
from typing import Any

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from continuum_drake.pcc import PccModel
from continuum_drake.simulation import run_diagram
from continuum_drake.slave import FEEDFORWARDS, LAWS
from continuum_drake.teleop import AddOctArmSlave, TeleopConfig, rest_command, slave_model
from continuum_drake.validation import require_choice, require_positive

STEP_TIME = 0.5
"""When the distal command steps [s]."""


def distal_step(
    feedforward: str = "none",
    bend: float = 1.0,
    duration: float = 3.0,
    config: TeleopConfig = None,
    mass_scale: float = 1.0,
    stiffness_scale: float = 1.0,
) -> dict[str, Any]:
    """The OctArm slave (``AddOctArmSlave``, no surface) holding its proximal section straight
    while the distal section's V command steps by ``bend`` [rad] at ``STEP_TIME`` (the slave
    controller's slew limit ramps it), with the slave controller's ``feedforward``
    (``FEEDFORWARDS``), its model's masses and stiffnesses ``mass_scale`` and
    ``stiffness_scale`` times the plant's. Returns {"times" [s], "proximal" (T, 3) and "distal"
    (T, 3) section bends (U, V [rad], s [m]), "proximal_peak_rad": the largest |U|, |V| of the
    proximal section after the step, "distal_final_rad": the distal V at the end, "pressures"
    (T, 3N) [Pa], "real_time_factor"}."""
    require_choice("feedforward", feedforward, FEEDFORWARDS)
    require_positive("duration", duration)
    base = TeleopConfig(surface=None) if config is None else config
    gains = replace(
        base.slave_controller,
        feedforward=feedforward,
        model_mass_scale=mass_scale,
        model_stiffness_scale=stiffness_scale,
    )
    config = replace(base, slave_controller=gains)
    model = slave_model(config)
    before = rest_command(model)
    after = before.copy()
    after[3 * (model.num_sections - 1) + 1] += bend
    builder = DiagramBuilder()
    slave = AddOctArmSlave(builder, config)
    end = max(duration, STEP_TIME) + 1.0
    command = builder.AddNamedSystem(
        "command",
        TrajectorySource(
            PiecewisePolynomial.ZeroOrderHold(
                [0.0, STEP_TIME, end], np.stack([before, after, after], axis=1)
            )
        ),
    )
    age = builder.AddNamedSystem("command_age", ConstantVectorSource([0.0]))
    controller = slave.slave_controller
    builder.Connect(command.get_output_port(), controller.GetInputPort("command"))
    builder.Connect(age.get_output_port(0), controller.GetInputPort("command_age"))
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
    config: TeleopConfig = None,
    law: str = "pd",
) -> dict[str, Any]:
    """The OctArm slave (no surface) following ``sweep_command`` for ``duration`` [s] with the
    slave controller's pressure ``law`` (``LAWS``) and ``feedforward`` (``FEEDFORWARDS``), its
    model's masses ``mass_scale`` and stiffnesses ``stiffness_scale`` times the plant's (for
    "adaptive": its estimator's wrong start). Returns {"times" [s], "tracking_rms_rad": the RMS
    bend error over the last half, "pressures" (K, 3N) [Pa] at the controller's updates,
    "real_time_factor"}; with "adaptive" also "masses" (T, N) estimated [kg], "stiffness" (T, N)
    estimated stiffness over the plant's, "true_masses" (N) [kg], "mass_error" (T, N) and
    "stiffness_error" (T, N) relative, "fallback" (T); with law "mpc" "solve_times" (K) [s] and
    "mpc_fallback" (K)."""
    require_choice("feedforward", feedforward, FEEDFORWARDS)
    require_choice("law", law, LAWS)
    require_positive("duration", duration)
    base = TeleopConfig(surface=None) if config is None else config
    gains = replace(
        base.slave_controller,
        feedforward=feedforward,
        law=law,
        model_mass_scale=mass_scale,
        model_stiffness_scale=stiffness_scale,
    )
    config = replace(base, slave_controller=gains)
    model = slave_model(config)
    N = model.num_sections
    builder = DiagramBuilder()
    slave = AddOctArmSlave(builder, config)
    samples = np.arange(0.0, duration + 1.0, 0.01)
    command = builder.AddNamedSystem(
        "command",
        TrajectorySource(
            PiecewisePolynomial.FirstOrderHold(samples, sweep_command(model, samples))
        ),
    )
    age = builder.AddNamedSystem("command_age", ConstantVectorSource([0.0]))
    controller = slave.slave_controller
    builder.Connect(command.get_output_port(), controller.GetInputPort("command"))
    builder.Connect(age.get_output_port(0), controller.GetInputPort("command_age"))
    period = 0.02
    logged = {
        "bends": slave.octarm.GetOutputPort("section_bends"),
        "command": command.get_output_port(),
    }
    if feedforward == "adaptive":
        logged["estimates"] = slave.model_based.GetOutputPort("estimates")
        logged["fallback"] = slave.model_based.GetOutputPort("fallback")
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
        )
    return result


__all__ = [
    "STEP_TIME",
    "SWEEP_AMPLITUDE",
    "SWEEP_FREQUENCIES",
    "distal_step",
    "sweep_command",
    "sweep_tracking",
]
