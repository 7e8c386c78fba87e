"""``AddTeleoperationRecorder``: a rosbag2 recording of the Fig. 2.7 loop (docs/data.md): the
slave's joints, TF and URDF, the master's cables, the contact and the hand's wrenches, and every
other exported port as a ``continuum_drake_msgs/NamedVector``."""

import contextlib
from collections.abc import Iterator
from typing import Optional

from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort

from continuum_drake.data.recorder import (
    RecordingConfig,
    RosRecorder,
    Signal,
    cable_joint_state,
    combined,
    contact_markers,
    contact_wrench,
    named_signal,
    robot_joint_state,
    robot_tf,
    section_frames_tf,
    section_wrenches,
)
from continuum_drake.data.run_recording import run_recording
from continuum_drake.multibody import to_urdf
from continuum_drake.network.model_mediated import MODEL_FIELDS
from continuum_drake.params import HAPTOCT
from continuum_drake.pcc import PccModel

PER_SECTION_UNITS = {
    "master_configuration": ("rad", "rad", "m"),
    "master_command": ("rad", "rad", "m"),
    "slave_command": ("rad", "rad", "m"),
    "master_velocity": ("rad/s", "rad/s", "m/s"),
}
"""Ports in section coordinates (u, v, s per section) and the units of each."""

UNITS = {
    "pressures": "Pa",
    "measured_pressures": "Pa",
    "slave_tendon_lengths": "m",
    "observed_energy": "J",
}
"""The unit of every entry of the other ports that have one."""


def teleoperation_signals(
    ports: dict, model: PccModel, master_sections: int = HAPTOCT.num_sections
) -> list[Signal]:
    """The ``Signal``s of the ``AddTeleoperation`` ports ``ports`` that exist (name ->
    OutputPort), for the slave ``model`` and a master of ``master_sections`` sections."""
    signals, frames = [], []
    if "slave_state" in ports:
        signals += [robot_joint_state("/joint_states", model, "slave_state")]
        frames += [robot_tf(model, "slave_state")]
    if "master_configuration" in ports:  # the HaptOct beside it (MASTER_BASE_OFFSET)
        frames += [section_frames_tf("master_configuration", master_sections)]
    if "estimated_state" in ports:
        signals += [robot_joint_state("/estimated/joint_states", model, "estimated_state")]
    cables = [f"cable_s{i}_{k}" for i in range(master_sections) for k in range(3)]
    if "master_cable_lengths" in ports:
        tensions = "cable_forces" if "cable_forces" in ports else None
        signals += [cable_joint_state("/master/cables", cables, "master_cable_lengths", tensions)]
    if "contact_force" in ports:
        signals += [contact_wrench("/slave/contact_wrench", "contact_surface", "contact_force")]
    if {"contact_points", "contact_forces", "contact_count"} <= set(ports):  # a BodyContact
        slots = ports["contact_points"].size() // 3
        signals += [contact_markers("/slave/contacts", "world", slots)]
    if "hand_force" in ports:
        signals += section_wrenches("/master/hand_wrench", master_sections, "hand_force", "master")
    # /tf reads the configurations too; their numbers still get /signals/ topics of their own
    recorded = {port for signal in signals for port in signal.ports}
    if frames:
        signals += [combined(frames)]
    for name, port in sorted(ports.items()):
        if name in recorded:
            continue
        size = port.size()
        if name in PER_SECTION_UNITS:
            names = [f"s{i}_{axis}" for i in range(size // 3) for axis in ("u", "v", "s")]
            unit_list = list(PER_SECTION_UNITS[name]) * (size // 3)
        elif name == "environment_model" and size == len(MODEL_FIELDS):
            names, unit_list = list(MODEL_FIELDS), [""] * size
        else:
            names = [f"{name}[{k}]" for k in range(size)]
            unit_list = [UNITS.get(name, "")] * size
        signals.append(named_signal(f"/signals/{name}", name, names, unit_list))
    return signals


def AddTeleoperationRecorder(
    builder: DiagramBuilder,
    ports: dict[str, OutputPort],
    model: PccModel,
    config: RecordingConfig,
    master_sections: int = HAPTOCT.num_sections,
) -> RosRecorder:
    """Add a ``RosRecorder`` of ``teleoperation_signals`` to ``builder``, its inputs connected
    to ``ports``, with the slave's URDF (``to_urdf(model)``) on /robot_description. Close it
    when the run ends (``RosRecorder.close``)."""
    signals = teleoperation_signals(ports, model, master_sections)
    description = to_urdf(model, name="octarm") if "slave_state" in ports else None
    recorder = builder.AddNamedSystem(
        "bag_recorder", RosRecorder(config, signals, description, {"run": "teleoperation"})
    )
    try:
        for name in recorder.input_names():
            builder.Connect(ports[name], recorder.GetInputPort(name))
    except BaseException:
        recorder.close()
        raise
    return recorder


def AddTeleoperationRunRecorder(
    builder: DiagramBuilder, loop: Diagram, model: PccModel, label: str
) -> Optional[RosRecorder]:
    """Inside ``data.run_recording.recording_runs`` (a script's ``--bag``): an
    ``AddTeleoperationRecorder`` of every exported port of the teleoperation Diagram ``loop``
    (already in ``builder``; slave ``model``) into the bag of the run ``label``; else None.
    ``run_diagram`` or ``closing_recorders`` finishes it."""
    config = run_recording(label)
    if config is None:
        return None
    ports = {
        loop.get_output_port(i).get_name(): loop.get_output_port(i)
        for i in range(loop.num_output_ports())
    }
    return AddTeleoperationRecorder(builder, ports, model, config)


@contextlib.contextmanager
def teleoperation_recording(
    builder: DiagramBuilder,
    ports: dict[str, OutputPort],
    model: PccModel,
    config: Optional[RecordingConfig],
) -> Iterator[Optional[RosRecorder]]:
    """``AddTeleoperationRecorder`` when ``config`` is given (else None), closed when the
    block ends, however it ends: an error or Ctrl-C still leaves a finished bag."""
    recorder = None if config is None else AddTeleoperationRecorder(builder, ports, model, config)
    try:
        yield recorder
    finally:
        if recorder is not None:
            recorder.close()


__all__ = [
    "PER_SECTION_UNITS",
    "UNITS",
    "AddTeleoperationRecorder",
    "AddTeleoperationRunRecorder",
    "teleoperation_recording",
    "teleoperation_signals",
]
