"""``AddTeleoperationRecorder``: a rosbag2 recording of the Fig. 2.7 loop (docs/data.md): the
slave's joints, TF and URDF, the master's cables, the contact and the hand's wrenches, and every
other exported port as a ``continuum_drake_msgs/NamedVector``."""

from pydrake.systems.framework import DiagramBuilder, OutputPort

from continuum_drake.data.recorder import (
    RecordingConfig,
    RosRecorder,
    Signal,
    cable_joint_state,
    contact_wrench,
    named_signal,
    robot_joint_state,
    robot_tf,
    section_wrenches,
)
from continuum_drake.multibody import to_urdf
from continuum_drake.network.model_mediated import MODEL_FIELDS
from continuum_drake.pcc import PccModel

SECTION_COORDINATES = ("u", "v", "s")
_SECTION_UNITS = ("rad", "rad", "m")


def _per_section(sections: int, names=SECTION_COORDINATES, units=_SECTION_UNITS):
    return (
        [f"s{i}_{n}" for i in range(sections) for n in names],
        [u for _ in range(sections) for u in units],
    )


def teleoperation_signals(ports: dict, model: PccModel, master_sections: int) -> list[Signal]:
    """The ``Signal``s of the ``AddTeleoperation`` ports ``ports`` that exist (name ->
    OutputPort), for the slave ``model`` and a master of ``master_sections`` sections."""
    signals = []
    if "slave_state" in ports:
        signals += [robot_joint_state("/joint_states", model, "slave_state")]
        signals += [robot_tf(model, "slave_state")]
    if "estimated_state" in ports:
        signals += [robot_joint_state("/estimated/joint_states", model, "estimated_state")]
    cables = [f"cable_s{i}_{k}" for i in range(master_sections) for k in range(3)]
    if "master_cable_lengths" in ports:
        tensions = "cable_forces" if "cable_forces" in ports else None
        signals += [cable_joint_state("/master/cables", cables, "master_cable_lengths", tensions)]
    if "contact_force" in ports:
        signals += [contact_wrench("/slave/contact_wrench", "contact_surface", "contact_force")]
    if "hand_force" in ports:
        signals += section_wrenches("/master/hand_wrench", master_sections, "hand_force", "master")
    known = {"slave_state", "estimated_state", "master_cable_lengths", "contact_force"}
    known |= {"hand_force", "cable_forces"}
    units = {
        "pressures": "Pa",
        "measured_pressures": "Pa",
        "slave_tendon_lengths": "m",
        "cable_forces": "N",
        "observed_energy": "J",
    }
    for name, port in sorted(ports.items()):
        if name in known:
            continue
        size = port.size()
        if name in ("master_configuration", "master_command", "slave_command", "master_velocity"):
            names, unit_list = _per_section(size // 3)
            if name == "master_velocity":
                unit_list = [u + "/s" for u in unit_list]
        elif name in ("environment_model",) and size == len(MODEL_FIELDS):
            names, unit_list = list(MODEL_FIELDS), [""] * size
        else:
            names = [f"{name}[{k}]" for k in range(size)]
            unit_list = [units.get(name, "")] * size
        signals.append(named_signal(f"/signals/{name}", name, names, unit_list))
    return signals


def AddTeleoperationRecorder(
    builder: DiagramBuilder,
    ports: dict[str, OutputPort],
    model: PccModel,
    master_sections: int,
    config: RecordingConfig,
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


__all__ = ["AddTeleoperationRecorder", "teleoperation_signals"]
