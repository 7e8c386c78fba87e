"""``RosRecorder``: a ``LeafSystem`` that writes its inputs as ROS 2 messages at a fixed rate to
a rosbag2 recording and/or a live Foxglove view (docs/data.md). ``RecordingConfig`` is the
logging block of a configuration; the ``Signal``
factories say how a port becomes a ROS 2 message: ``robot_joint_state`` and ``robot_tf`` (a
``PccModel``'s URDF joints, so RViz or Foxglove draw the robot of ``/robot_description``),
``cable_joint_state``, ``contact_wrench``, ``section_wrenches`` and ``named_signal``."""

import atexit
import os
import signal as signals_os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Optional

from pydrake.systems.framework import Context, EventStatus, LeafSystem

from continuum_drake.data import ros_types
from continuum_drake.data.rosbag import RosbagWriter, Topic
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


class _Output:
    """Where a recorder's samples go, in this process: the messages of ``signals`` built from
    each sample and written to a rosbag2 folder and/or a live view (``config``), with
    ``robot_description`` once at t = 0."""

    def __init__(self, config, signals, topics, robot_description, data, origin_ns) -> None:
        self.signals, self.origin_ns, self.sinks = signals, origin_ns, []
        self.port = None
        try:  # the server first: a port in use leaves no bag folder behind
            if config.foxglove_port is not None:
                from continuum_drake.data.foxglove_live import FoxgloveLive

                live = FoxgloveLive(topics, config.foxglove_port, config.foxglove_host)
                self.sinks.append(live)
                self.port = live.port
            if config.directory is not None:
                self.sinks.append(
                    RosbagWriter(config.directory, topics, config.split_duration, data)
                )
        except BaseException:
            self.close()
            raise
        if robot_description is not None:  # once, at t = 0 (the live view repeats it)
            message = ros_types.string_message(robot_description)
            for sink in self.sinks:
                sink.write("/robot_description", message, origin_ns)

    def write_sample(self, t: float, values: dict) -> None:
        stamp_ns = self.origin_ns + int(round(t * 1e9))
        for signal in self.signals:
            message = signal.message([values[p] for p in signal.ports], stamp_ns)
            for sink in self.sinks:
                sink.write(signal.topic.name, message, stamp_ns)

    def close(self) -> None:
        close_all(self.sinks)


def close_all(closables: Sequence) -> None:
    """``close()`` every one of ``closables``, the others still when one raises; then raise
    the first error."""
    errors = []
    for closable in closables:
        try:
            closable.close()
        except Exception as error:
            errors.append(error)
    if errors:
        raise errors[0]


WRITE_TIMEOUT = 60.0
"""How long [s] a recorder waits for its writer process to start or to finish the bag."""


def _portable(error: BaseException) -> BaseException:
    """``error`` if it pickles (to cross the pipe), else a RuntimeError with its type, message
    and the writer's traceback."""
    import pickle
    import traceback

    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:
        where = "".join(traceback.format_exception(error)).strip()
        return RuntimeError(
            f"the recorder's writer process: {type(error).__name__}: {error}\n{where}"
        )


def _serve(connection, recorder_end, make_output) -> None:
    """The writer process: build the ``_Output``, then write every sample received until the
    recorder closes it or its process ends (end of file, or a message torn by its end: the bag
    is finished either way)."""
    recorder_end.close()  # the fork's copy: else the pipe never ends when the recorder dies
    signals_os.signal(
        signals_os.SIGINT, signals_os.SIG_IGN
    )  # Ctrl-C: the recorder's close finishes
    try:  # any core: the recorder's process may be pinned to one (docs/distributed.md)
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (AttributeError, OSError):
        pass
    try:
        output = make_output()
    except BaseException as error:
        connection.send(("error", _portable(error)))
        return
    connection.send(("ready", output.port))
    failure = None
    while True:
        try:
            item = connection.recv()
        except Exception:  # the recorder's process is gone, or its last message is torn
            item = None
        if item is None:
            break
        if failure is None:
            try:
                output.write_sample(*item)
            except Exception as error:  # reported at the next sample; the bag is kept
                failure = error
                connection.send(("error", _portable(error)))
    closing = None
    try:
        output.close()
    except Exception as error:
        closing = _portable(error)
    try:
        connection.send(("closed", closing))
    except OSError:
        pass


def writer_process_possible() -> bool:
    """Whether a recorder may fork its writer process here: not in a daemonic process (a
    ``multiprocessing`` worker may have no children) and not while other Python threads run
    (a fork copies their locks as they are; Meshcat's or LCM's threads, for example)."""
    import multiprocessing
    import threading

    return not multiprocessing.current_process().daemon and threading.active_count() == 1


class _WriterProcess:
    """A ``_Output`` in a child process (forked, so the signals need no pickling): the loop
    pays only for reading its ports and sending their values; the messages are built,
    encoded and written on another core. Errors there are raised here, at the next sample or
    at ``close``."""

    def __init__(self, make_output) -> None:
        import multiprocessing

        context = multiprocessing.get_context("fork")
        self._connection, child = context.Pipe()
        self._process = context.Process(
            target=_serve,
            args=(child, self._connection, make_output),
            name="bag-writer",
            daemon=True,
        )
        self._process.start()
        child.close()
        self.closed = False
        try:
            kind, value = self._receive("start")
        except BaseException:
            self._end()
            raise
        if kind == "error":
            self._end()
            raise value
        self.port = value
        atexit.register(self.close)  # a recording nobody closed is still finished at exit

    def _end(self) -> None:
        """Close the pipe and reap the process (killed if it does not end)."""
        self.closed = True
        self._connection.close()
        self._process.join(WRITE_TIMEOUT)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()

    def _ended(self) -> RuntimeError:
        self._process.join(1.0)
        code = self._process.exitcode
        return RuntimeError(
            "the recorder's writer process ended" + ("" if code is None else f" (exit code {code})")
        )

    def _receive(self, what: str):
        if not self._connection.poll(WRITE_TIMEOUT):
            self._process.kill()
            raise RuntimeError(f"the recorder's writer process did not {what} in {WRITE_TIMEOUT} s")
        try:
            return self._connection.recv()
        except EOFError:
            raise self._ended() from None

    def write_sample(self, t: float, values: dict) -> None:
        if self.closed:
            raise ValueError("the recording is closed")
        if self._connection.poll():
            try:
                kind, value = self._connection.recv()
            except EOFError:
                raise self._ended() from None
            if kind == "error":
                raise value
        # Ctrl-C waits for the message to be whole: a torn one would lose the bag's last file.
        blocked = signals_os.pthread_sigmask(signals_os.SIG_BLOCK, {signals_os.SIGINT})
        try:
            self._connection.send((t, values))
        except OSError:  # a broken pipe: the writer is gone
            raise self._ended() from None
        finally:
            signals_os.pthread_sigmask(signals_os.SIG_SETMASK, blocked)

    def close(self) -> None:
        if self.closed:
            return
        atexit.unregister(self.close)
        unreported = None  # a sample's error not yet raised, then the bag's closing error
        try:
            try:
                self._connection.send(None)
            except OSError:  # already gone: what it wrote is all there is
                raise self._ended() from None
            while True:
                kind, value = self._receive("finish the bag")
                if kind in ("error", "closed"):
                    unreported = unreported or value
                if kind == "closed":
                    break
        finally:
            self._end()
        if unreported is not None:
            raise unreported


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
            return _Output(config, self.signals, topics, robot_description, data, self.origin_ns)

        forked = config.writer == "process" and writer_process_possible()
        self._output = _WriterProcess(make_output) if forked else make_output()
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
    "close_all",
    "combined",
    "contact_wrench",
    "named_signal",
    "recording_from",
    "robot_joint_state",
    "robot_tf",
    "section_frames_tf",
    "section_wrenches",
    "urdf_joint_names",
    "writer_process_possible",
]
