"""The model-based controllers on the OctArm slave (docs/control.md): ``distal_step``, the
proximal section's reaction to a distal step with and without ``ReactionCancelling``."""

from dataclasses import replace
from typing import Any

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from continuum_drake.simulation import run_diagram
from continuum_drake.slave import FEEDFORWARDS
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


__all__ = ["STEP_TIME", "distal_step"]
