"""A person at the master through a browser: 2.2.9's experiment with the scripted operator
replaced by Meshcat sliders (``browser.SliderIntent``), master and slave drawn side by side
live (``browser.MeshcatTeleopView``), paced to the wall clock."""

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Optional, TextIO

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, OutputPort

from continuum_drake.browser import MeshcatTeleopView, SliderIntent
from continuum_drake.data.run_recording import closing_recorders, run_recording
from continuum_drake.experiments.teleoperation import EXPERIMENTS, experiment_config
from continuum_drake.teleop import AddTeleoperation
from continuum_drake.teleop.recording import AddTeleoperationRecorder
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
)


@dataclass
class BrowserOperatorConfig:
    """The settings of ``diagrams/browser_operator.py``."""

    experiment: str = "unknown_obstacle"
    """One of 2.2.9's experiments (``EXPERIMENTS``)."""
    delay: float = 0.1
    """One-way delay of both links [s]."""
    duration: float = 120.0
    """Run length [s] from when a browser opens the page."""
    wait_timeout: float = 300.0
    """How long to wait for a browser [s] (0: start at once)."""
    meshcat_port: int = 0
    """Meshcat's port (0: the first free from 7000)."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_choice("experiment", self.experiment, EXPERIMENTS)
        require_nonnegative("delay", self.delay)
        require_positive("duration", self.duration)
        require_nonnegative("wait_timeout", self.wait_timeout)
        require_int("meshcat_port", self.meshcat_port, 0, 65535)


def start_meshcat(port: Optional[int] = None) -> Meshcat:
    """A Meshcat server on ``port`` (None: Drake's first free port from 7000)."""
    params = MeshcatParams()
    if port is not None:
        params.port = int(port)
    return Meshcat(params)


def AddBrowserView(
    builder: DiagramBuilder,
    meshcat: Meshcat,
    master_configuration: OutputPort,
    slave_configuration: OutputPort,
    cable_forces: OutputPort,
    rate: float = 15.0,
) -> MeshcatTeleopView:
    """Add a ``MeshcatTeleopView`` named "browser_view" fed by the three output ports."""
    view = builder.AddNamedSystem("browser_view", MeshcatTeleopView(meshcat, rate=rate))
    builder.Connect(master_configuration, view.GetInputPort("master_configuration"))
    builder.Connect(slave_configuration, view.GetInputPort("slave_configuration"))
    builder.Connect(cable_forces, view.GetInputPort("cable_forces"))
    return view


def _value(port, root_context):
    return np.asarray(port.Eval(port.get_system().GetMyContextFromRoot(root_context)))


def run_browser_teleoperation(
    experiment: str = "unknown_obstacle",
    delay: float = 0.1,
    duration: float = 60.0,
    meshcat: Optional[Meshcat] = None,
    ready: Optional[Callable[[str], Any]] = None,
    wait_timeout: float = 300.0,
    stream: Optional[TextIO] = None,
) -> dict[str, Any]:
    """Run ``experiment`` for ``duration`` [s] of wall-clock time with the operator's hand on
    Meshcat sliders (``meshcat``: a ``pydrake.geometry.Meshcat``, default a new one), the
    in-process loop and the live view; ``ready(url)`` is called once the page can be opened,
    and the run starts when a browser has opened it (TimeoutError after ``wait_timeout`` [s];
    0: start at once).
    Returns a summary: the final slider, master and slave configurations and the largest
    displayed cable force of the 0.5 s samples."""
    stream = sys.stderr if stream is None else stream
    meshcat = start_meshcat() if meshcat is None else meshcat
    base = experiment_config(experiment, delay, duration)
    intent = SliderIntent(meshcat, initial=base.intent(0.0)[0])
    config = replace(base, intent=intent, with_slave=True)
    builder = DiagramBuilder()
    loop = AddTeleoperation(builder, config)
    ports = loop.ports
    AddBrowserView(
        builder,
        meshcat,
        ports["master_configuration"],
        ports["slave_section_bends"],
        ports["cable_forces"],
    )
    recording = run_recording(f"browser_{experiment}")  # inside recording_runs (--bag)
    if recording is not None:
        AddTeleoperationRecorder(builder, ports, loop.slave.model, recording)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(1.0)
    context = simulator.get_mutable_context()
    with closing_recorders(diagram):  # a timeout waiting for a browser still closes it
        if ready is not None:
            ready(meshcat.web_url())
        if wait_timeout:
            print(
                f"browser operator: open {meshcat.web_url()} (waiting up to {wait_timeout:g} s)",
                file=stream,
                flush=True,
            )
            deadline = time.monotonic() + wait_timeout
            while meshcat.GetNumActiveConnections() == 0:
                if time.monotonic() > deadline:
                    raise TimeoutError(
                        f"no browser opened {meshcat.web_url()} within {wait_timeout:g} s"
                    )
                time.sleep(0.05)
        simulator.Initialize()  # after the wait: the wall-clock pacing starts here
        largest, t = 0.0, 0.0
        start = time.monotonic()
        while t < duration - 1e-9:
            t = min(t + 0.5, duration)
            simulator.AdvanceTo(t)
            largest = max(largest, float(np.max(_value(ports["cable_forces"], context))))
            if abs(t - round(t)) < 1e-9:
                print(f"  browser operator: {t:5.1f} / {duration:g} s", file=stream, flush=True)
    return {
        "experiment": experiment,
        "one_way_delay_s": delay,
        "duration_s": duration,
        "real_time_factor": duration / (time.monotonic() - start),
        "sliders": intent.values().tolist(),
        "master_configuration": _value(ports["master_configuration"], context).tolist(),
        "slave_section_bends": _value(ports["slave_section_bends"], context).tolist(),
        "max_cable_force_N": largest,
    }
