"""Run a teleoperation loop and log every exported port: ``simulate_teleoperation``."""

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from continuum_drake.data.run_recording import run_recording
from continuum_drake.pcc import PccModel
from continuum_drake.simulation import run_diagram
from continuum_drake.teleop.config import TeleopConfig
from continuum_drake.teleop.loop import AddTeleoperation
from continuum_drake.teleop.octarm_slave import slave_model
from continuum_drake.teleop.recording import teleoperation_recording

LOGGED_PORTS = (
    "cable_forces",
    "master_configuration",
    "master_cable_lengths",
    "hand_force",
    "felt_slave_error",
    "slave_command",
    "slave_state",
    "slave_section_bends",
    "pressures",
    "watchdog",
    "contact_force",
    "observed_energy",
    "environment_model",
    "rendered_model",
    "master_velocity",
    "slave_contact_forces",
    "estimated_state",
    "estimated_contact_forces",
    "proximal_model",
    "predicted_proximal_error",
    "contact_points",
    "contact_forces",
    "contact_count",
)
"""The exported ports ``simulate_teleoperation`` logs by default (those the diagram has). Each
logged port is evaluated every ``log_period``; logging every port costs about 15% of the run."""


@dataclass
class TeleopRun:
    """A finished run: ``signals`` maps each exported port of ``MakeTeleoperation`` to its
    samples (rows at ``times`` [s], every ``config.log_period``); ``summary`` is filled by the
    experiment that ran it."""

    config: TeleopConfig
    times: np.ndarray
    signals: dict
    wall_time: float
    model: PccModel
    summary: dict = None
    recorder_statistics: Optional[dict] = None
    """With ``config.recording``: the recorder's ``statistics()`` (publishes, busy_s)."""

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.config.duration / self.wall_time


def run_label(config: TeleopConfig) -> str:
    """A run's name for its bag folder: experiment, channel and one-way delay [ms]."""
    channel = type(config.channel).__name__.removesuffix("ChannelConfig").lower() or "channel"
    delay_ms = 1000 * config.master_to_slave.delay
    return f"{config.experiment}_{channel}_delay{delay_ms:g}ms"


def simulate_teleoperation(
    config: TeleopConfig,
    progress: Optional[Callable[[float, float], None]] = None,
    teleoperation: Optional[Diagram] = None,
    ports: Optional[Sequence[str]] = LOGGED_PORTS,
) -> TeleopRun:
    """Simulate the loop of ``config`` (built with ``AddTeleoperation``, or the given
    ``teleoperation`` Diagram made by ``MakeTeleoperation(config)``) for ``config.duration``
    with ``config.simulator_config``, logging the ``ports`` it has (None: every exported port)
    every ``config.log_period``; ``progress(t, duration)`` every simulated second. It records
    ``config.recording``, or inside ``data.run_recording.recording_runs`` a bag named
    ``run_label(config)``. Returns ``TeleopRun``."""
    builder = DiagramBuilder()
    if teleoperation is None:
        handles = AddTeleoperation(builder, config)
        available = handles.ports
        model = handles.slave.model if handles.slave is not None else slave_model(config)
    else:
        plants = [n for n in ("octarm", "tendril") if teleoperation.HasSubsystemNamed(n)]
        model = teleoperation.GetSubsystemByName(plants[0]).model if plants else slave_model(config)
        loop = builder.AddNamedSystem("teleoperation", teleoperation)
        available = {
            loop.get_output_port(i).get_name(): loop.get_output_port(i)
            for i in range(loop.num_output_ports())
        }
    if ports is not None:
        unknown = set(ports) - set(available) - set(LOGGED_PORTS)
        if unknown:
            raise ValueError(
                f"ports {sorted(unknown)} are not exported by the teleoperation diagram "
                f"({sorted(available)})"
            )
    loggers = {
        name: LogVectorOutput(port, builder, config.log_period)
        for name, port in available.items()
        if ports is None or name in ports
    }
    recording = config.recording
    if recording is None:  # inside data.run_recording.recording_runs (a script's --bag)
        recording = run_recording(run_label(config))
    with teleoperation_recording(builder, available, model, recording) as recorder:
        diagram = builder.Build()
        stats = run_diagram(diagram, config.duration, config.simulator_config, progress=progress)
    context = stats.simulator.get_context()
    signals, times = {}, None
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        times = log.sample_times() if times is None else times
        signals[name] = log.data().T
    recorded = recorder.statistics() if recorder is not None else None
    return TeleopRun(config, times, signals, stats.wall_time, model, None, recorded)
