"""``RosRecorder``: a ``LeafSystem`` that writes its inputs as ROS 2 messages at a fixed rate to
a rosbag2 recording and/or a live Foxglove view (docs/data.md). ``RecordingConfig`` is the
logging block of a configuration; the ``Signal``
factories say how a port becomes a ROS 2 message: ``robot_joint_state`` and ``robot_tf`` (a
``PccModel``'s URDF joints, so RViz or Foxglove draw the robot of ``/robot_description``),
``cable_joint_state``, ``contact_wrench``, ``section_wrenches`` and ``named_signal``."""

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.systems.framework import Context, EventStatus, LeafSystem

from continuum_drake.data import ros_types
from continuum_drake.data.rosbag import Topic
from continuum_drake.data.writer import (
    SampleWriter,
    WriterProcess,
    writer_process_possible,
)
from continuum_drake.pcc import PccModel
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_instance,
    require_int,
    require_positive,
    require_rate,
)

STAMP_ORIGINS = ("wall_clock", "zero")
"""Where a recording's stamps start: the wall clock when the recorder is built (ROS tools show
dates), or the epoch (stamps are simulated time)."""


WRITERS = ("process", "inline")
"""Where a recording's messages are built and written (``RecordingConfig.writer``)."""


@dataclass
class RecordingConfig:
    """The logging block of a configuration: record a rosbag2 folder ``directory`` (new or
    empty; None: no file) and/or serve the same topics live to Foxglove on
    ``foxglove_host``:``foxglove_port`` (None: no server; 0: a free port), at ``rate`` [Hz], in
    MCAP files of ``split_duration`` [s] of simulated time, stamped from ``stamp_origin``
    (``STAMP_ORIGINS``) plus simulated time."""

    directory: Optional[str] = "rosbag2"
    foxglove_port: Optional[int] = None
    foxglove_host: str = "127.0.0.1"
    rate: float = 100.0
    split_duration: float = 1.0
    stamp_origin: str = "wall_clock"
    writer: str = "process"
    """Who builds and writes the messages (``WRITERS``): a forked "process" (the loop pays
    only for reading its ports) or "inline" in the loop's own process."""

    def __post_init__(self):
        require_fields(self)
        if self.directory is not None:
            require_instance("directory", self.directory, str)
            if not self.directory:
                raise ValueError("directory must name the bag's folder (or be None: no bag)")
        if self.foxglove_port is not None:
            require_int("foxglove_port", self.foxglove_port, 0, 65535)
        if self.directory is None and self.foxglove_port is None:
            raise ValueError("directory and foxglove_port are both None: nothing to record")
        require_instance("foxglove_host", self.foxglove_host, str)
        require_rate("rate", self.rate)
        require_positive("split_duration", self.split_duration)
        require_choice("stamp_origin", self.stamp_origin, STAMP_ORIGINS)
        require_choice("writer", self.writer, WRITERS)


def recording_from(bag: str = "", foxglove_port: int = -1) -> Optional[RecordingConfig]:
    """The ``RecordingConfig`` of a program's flat settings: ``bag`` a rosbag2 folder ("": none)
    and ``foxglove_port`` a live view's port (-1: none; 0: a free one); None when neither."""
    require_instance("bag", bag, str)
    require_int("foxglove_port", foxglove_port, -1, 65535)
    if not bag and foxglove_port < 0:
        return None
    return RecordingConfig(bag or None, foxglove_port if foxglove_port >= 0 else None)


@dataclass
class Signal:
    """One recorded topic: ``topic`` (``Topic``), the sizes of the input ports it reads
    (``sizes``, named ``ports``) and ``message(values, stamp_ns)``: the ROS message dictionary
    of their values at one publish."""

    topic: Topic
    ports: Sequence[str]
    sizes: Sequence[int]
    message: Callable[[list, int], dict]


def _urdf_plant(model: PccModel):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from continuum_drake.multibody import to_urdf

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(to_urdf(model), "urdf")
    plant.Finalize()
    return plant


def urdf_joint_names(model: PccModel) -> list[str]:
    """The names of ``to_urdf(model)``'s moving joints in the order of its plant's positions
    (q_mbp = P q + p0, ``multibody_projection``)."""
    plant = _urdf_plant(model)
    names = [""] * plant.num_positions()
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        for k in range(joint.num_positions()):
            names[joint.position_start() + k] = joint.name()
    return names


def robot_joint_state(topic: str, model: PccModel, port: str = "state") -> Signal:
    """sensor_msgs/JointState of ``model``'s URDF joints from its state [q; qd] (input
    ``port``): position [rad, m] and velocity [rad/s, m/s]."""
    from continuum_drake.pcc.multibody_chain import multibody_projection

    names, (P, p0), nq = urdf_joint_names(model), multibody_projection(model), model.nq

    def message(values, stamp_ns):
        q, qd = values[0][:nq], values[0][nq:]
        return ros_types.joint_state(stamp_ns, names, P @ q + p0, P @ qd)

    return Signal(Topic(topic, ros_types.JOINT_STATE), [port], [2 * nq], message)


def robot_tf(model: PccModel, port: str = "state", prefix: str = "") -> Signal:
    """tf2_msgs/TFMessage on /tf: every joint of ``to_urdf(model)`` (parent link to child link,
    the moving ones at the state [q; qd] of input ``port``), and the frames ``section<i>`` at
    each section's end (children of its last segment's link). Frame names get ``prefix``."""
    from pydrake.math import RigidTransform

    from continuum_drake.pcc.multibody_chain import multibody_projection, segment_end_offset

    plant = _urdf_plant(model)
    context = plant.CreateDefaultContext()
    P, p0 = multibody_projection(model)
    nq = model.nq
    ends = segment_end_offset(model)
    n = model.segments_per_section
    fixed = [  # (parent, child, X): the welds and the section ends, the same every publish
        (f"seg{(i + 1) * n - 1}", f"section{i}", RigidTransform([0.0, 0.0, ends[(i + 1) * n - 1]]))
        for i in range(model.num_sections)
    ]
    moving = []  # (parent, child, parent frame, child frame)
    for joint in (plant.get_joint(i) for i in plant.GetJointIndices()):
        parent, child = joint.parent_body(), joint.child_body()
        if joint.num_positions() == 0:
            X = plant.CalcRelativeTransform(context, parent.body_frame(), child.body_frame())
            fixed.append((parent.name(), child.name(), X))
        else:
            moving.append((parent.name(), child.name(), parent.body_frame(), child.body_frame()))
    moving = [(prefix + a, prefix + b, fa, fb) for a, b, fa, fb in moving]
    fixed = [(prefix + a, prefix + b, X) for a, b, X in fixed]

    def message(values, stamp_ns):
        plant.SetPositions(context, P @ values[0][:nq] + p0)
        transforms = [
            ros_types.transform_stamped(
                stamp_ns, parent, child, plant.CalcRelativeTransform(context, fa, fb)
            )
            for parent, child, fa, fb in moving
        ]
        transforms += [
            ros_types.transform_stamped(stamp_ns, parent, child, X) for parent, child, X in fixed
        ]
        return ros_types.tf_message(transforms)

    return Signal(Topic("/tf", ros_types.TF_MESSAGE), [port], [2 * nq], message)


MASTER_BASE_OFFSET = (0.0, -0.5, 0.0)
"""Where ``section_frames_tf`` puts a second robot's base in ``world`` by default [m]: the
master half a metre beside the slave, so both show in one 3D view."""


def section_frames_tf(
    port: str,
    sections: int,
    prefix: str = "master_",
    base_offset: Sequence[float] = MASTER_BASE_OFFSET,
) -> Signal:
    """tf2_msgs/TFMessage on /tf of a robot given in section coordinates (input ``port``:
    u, v [rad], s [m] per section, such as the HaptOct's ``master_configuration``): frame
    ``<prefix>base`` at ``base_offset`` [m] in ``world``, and ``<prefix>section<i>`` at the tip
    of section i, a child of the previous one (``kinematics.allen_transform``)."""
    from pydrake.math import RigidTransform

    from continuum_drake.kinematics import allen_transform

    require_int("sections", sections, 1, 64)
    base = RigidTransform([float(x) for x in base_offset])
    frames = [f"{prefix}base"] + [f"{prefix}section{i}" for i in range(sections)]

    def message(values, stamp_ns):
        transforms = [ros_types.transform_stamped(stamp_ns, "world", frames[0], base)]
        q = values[0]
        for i in range(sections):
            X = RigidTransform(allen_transform(*q[3 * i : 3 * i + 3]))
            transforms.append(ros_types.transform_stamped(stamp_ns, frames[i], frames[i + 1], X))
        return ros_types.tf_message(transforms)

    return Signal(Topic("/tf", ros_types.TF_MESSAGE), [port], [3 * sections], message)


def combined(signals: Sequence[Signal]) -> Signal:
    """One ``Signal`` of several on the same topic whose messages are lists of transforms
    (/tf): their ports read together and their transforms in one message per publish."""
    signals = list(signals)
    if not signals or len({s.topic.name for s in signals}) != 1:
        raise ValueError("combined needs signals that all publish on one topic")
    ports, sizes, spans = [], [], []
    for signal in signals:
        spans.append((len(ports), len(ports) + len(signal.ports)))
        ports += list(signal.ports)
        sizes += list(signal.sizes)

    def message(values, stamp_ns):
        transforms = []
        for signal, (a, b) in zip(signals, spans):
            transforms += signal.message(values[a:b], stamp_ns)["transforms"]
        return ros_types.tf_message(transforms)

    return Signal(signals[0].topic, ports, sizes, message)


def cable_joint_state(
    topic: str, names: Sequence[str], lengths: str, tensions: Optional[str] = None
) -> Signal:
    """sensor_msgs/JointState of cables: position the lengths [m] (input ``lengths``), effort
    the tensions [N] (input ``tensions``, when given)."""
    names = list(names)
    ports = [lengths] + ([tensions] if tensions else [])

    def message(values, stamp_ns):
        effort = values[1] if len(values) > 1 else ()
        return ros_types.joint_state(stamp_ns, names, values[0], (), effort)

    return Signal(Topic(topic, ros_types.JOINT_STATE), ports, [len(names)] * len(ports), message)


def contact_wrench(topic: str, frame_id: str, port: str = "contact_force") -> Signal:
    """geometry_msgs/WrenchStamped of a surface's normal contact force [N] (input ``port``,
    one entry): force along z of ``frame_id`` (the surface's frame, z its normal)."""

    def message(values, stamp_ns):
        return ros_types.wrench_stamped(stamp_ns, frame_id, [0.0, 0.0, values[0][0]], [0.0] * 3)

    return Signal(Topic(topic, ros_types.WRENCH_STAMPED), [port], [1], message)


def contact_markers(
    topic: str,
    frame_id: str,
    slots: int,
    metres_per_newton: float = 0.02,
    ports: tuple[str, str, str] = ("contact_points", "contact_forces", "contact_count"),
) -> Signal:
    """visualization_msgs/Marker (LINE_LIST, red) of ``BodyContact``'s contacts: for each of the
    first ``contact_count`` of its ``contact_points`` and ``contact_forces`` (3 x ``slots``, in
    ``frame_id`` [m], [N]), a segment ending at the point along the force, ``metres_per_newton``
    long per newton (what ``visualization.MeshcatContactDrawer`` draws in Meshcat)."""

    def message(values, stamp_ns):
        points = np.asarray(values[0]).reshape(-1, 3)
        forces = np.asarray(values[1]).reshape(-1, 3)
        count = min(int(round(float(values[2][0]))), slots)
        segments = []
        for point, force in zip(points[:count], forces[:count]):
            segments += [point - metres_per_newton * force, point]
        return ros_types.line_list_marker(
            stamp_ns, frame_id, "contacts", 0, segments, 0.004, (0.9, 0.1, 0.1, 1.0)
        )

    return Signal(Topic(topic, ros_types.MARKER), list(ports), [3 * slots, 3 * slots, 1], message)


def section_wrenches(topic: str, sections: int, port: str, frame_prefix: str) -> list[Signal]:
    """One geometry_msgs/WrenchStamped per section ``i`` on ``<topic>/section<i>`` from a
    generalized force in section coordinates (input ``port``, 3 per section: the moments
    about u and v [N m] as torque x, y, the axial force [N] as force z) in frame
    ``<frame_prefix><i>``."""

    def make(i):
        def message(values, stamp_ns):
            u, v, s = values[0][3 * i : 3 * i + 3]
            return ros_types.wrench_stamped(stamp_ns, f"{frame_prefix}{i}", [0, 0, s], [u, v, 0])

        return Signal(
            Topic(f"{topic}/section{i}", ros_types.WRENCH_STAMPED), [port], [3 * sections], message
        )

    return [make(i) for i in range(sections)]


def named_signal(topic: str, port: str, names: Sequence[str], units: Sequence[str]) -> Signal:
    """continuum_drake_msgs/NamedVector of input ``port`` (one entry per name)."""
    names, units = list(names), list(units)

    def message(values, stamp_ns):
        return ros_types.named_vector(stamp_ns, names, units, values[0])

    return Signal(Topic(topic, ros_types.NAMED_VECTOR), [port], [len(names)], message)


class RosRecorder(LeafSystem):
    """Writes ``signals`` (``Signal``s) to a rosbag2 folder (``config.directory``) and/or serves
    them live (``config.foxglove_port``) every 1/``config.rate`` s, starting
    at t = 0, with ``robot_description`` (URDF text, optional) once on the latched topic
    /robot_description, stamped t = 0, when it is built.

    .. pydrake_system::

        name: RosRecorder
        input_ports:
        - <one per distinct Signal port name>

    Each message's stamp and log time are the origin (``config.stamp_origin``) plus the
    simulated time. With ``config.writer`` "process" (the default) a forked writer process
    builds, encodes and writes the messages, so a publish costs the loop only its port reads;
    where no process may be forked (``writer_process_possible``) it writes inline.
    The bag is written as the run goes (``RosbagWriter``: finished files every
    ``config.split_duration`` s); ``close()`` finishes it, as the functions that run a recorded
    diagram do in a ``finally`` (an exception or Ctrl-C then leaves a complete bag; so does a
    killed run with the writer process, which finishes the bag when its pipe closes)."""

    def __init__(
        self,
        config: RecordingConfig,
        signals: Sequence[Signal],
        robot_description: Optional[str] = None,
        custom_data: Optional[dict] = None,
    ) -> None:
        LeafSystem.__init__(self)
        require_instance("config", config, RecordingConfig)
        if not signals:
            raise ValueError("signals must name at least one Signal")
        self.config, self.signals = config, list(signals)
        sizes = {}
        for signal in self.signals:
            for port, size in zip(signal.ports, signal.sizes):
                if sizes.setdefault(port, size) != size:
                    raise ValueError(
                        f"input port {port!r} is read with sizes {sizes[port]} and {size}"
                    )
        self._inputs = {
            name: self.DeclareVectorInputPort(name, size) for name, size in sizes.items()
        }
        topics = [s.topic for s in self.signals]
        self.robot_description = robot_description
        if robot_description is not None:
            topics.append(Topic("/robot_description", ros_types.STRING, latched=True))
        self.origin_ns = time.time_ns() if config.stamp_origin == "wall_clock" else 0
        data = {"simulation_time_origin_ns": str(self.origin_ns), "writer": "continuum_drake"}
        data.update(custom_data or {})

        def make_output():
            return SampleWriter(
                config, self.signals, topics, robot_description, data, self.origin_ns
            )

        forked = config.writer == "process" and writer_process_possible()
        self._output = WriterProcess(make_output) if forked else make_output()
        self.writer = "process" if forked else "inline"
        """Who writes: "process" (a forked writer) or "inline" (``config.writer``, or no fork
        possible here)."""
        self.foxglove_port = self._output.port
        """The live view's port (the one chosen when ``config.foxglove_port`` is 0), or None."""
        self._busy = [0.0, 0]
        self.DeclarePeriodicPublishEvent(1.0 / config.rate, 0.0, self._publish)

    def _publish(self, context: Context) -> EventStatus:
        start = time.perf_counter()
        values = {name: port.Eval(context) for name, port in self._inputs.items()}
        self._output.write_sample(context.get_time(), values)
        self._busy[0] += time.perf_counter() - start
        self._busy[1] += 1
        return EventStatus.Succeeded()

    def write_sample(self, t: float, values: dict) -> None:
        """Write every signal at simulated time ``t`` [s] from ``values`` (input port name ->
        its value): what a publish does with the inputs, for a trajectory computed elsewhere
        (``run_recording.record_trajectory``). Times must not decrease."""
        self._output.write_sample(t, values)

    def statistics(self) -> dict[str, float]:
        """{publishes, busy_s: the wall time spent publishing in the loop [s]} so far
        (diagnostics of the recorder itself, as ``TickMonitor``'s; not simulation state)."""
        return {"publishes": self._busy[1], "busy_s": self._busy[0]}

    def input_names(self) -> list[str]:
        """The names of the input ports, one per distinct port the signals read."""
        return list(self._inputs)

    def close(self) -> None:
        """Finish the bag and stop the live server (idempotent; every sink is closed, and the
        first error raised after)."""
        self._output.close()


__all__ = [
    "STAMP_ORIGINS",
    "WRITERS",
    "RecordingConfig",
    "RosRecorder",
    "Signal",
    "MASTER_BASE_OFFSET",
    "cable_joint_state",
    "combined",
    "contact_markers",
    "contact_wrench",
    "named_signal",
    "recording_from",
    "robot_joint_state",
    "robot_tf",
    "section_frames_tf",
    "section_wrenches",
    "urdf_joint_names",
]
