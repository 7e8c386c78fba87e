"""Identification from a lab's own rosbag2 recording (docs/data.md): ``BagMapping`` (YAML) says
which topics and entries are the robot's coordinates and its commanded generalized forces;
``read_bag_log`` reads and resamples them (rosbags); ``identify_from_bag`` fits the sections'
stiffness, damping and torque scale with ``identification.identify_section_parameters``;
``write_identification`` writes the fitted robot as YAML a configuration loads
(``RobotConfig``), the fit with its confidence intervals, and a figure of the fitted model's
motion against the recorded one."""

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from continuum_drake.data import ros_types
from continuum_drake.identification import (
    SECTION_PARAMETERS,
    IdentificationResult,
    identify_section_parameters,
)
from continuum_drake.pcc import PccModel
from continuum_drake.robot import RobotConfig, SectionConfig
from continuum_drake.validation import (
    require,
    require_bool,
    require_fields,
    require_instance,
    require_int,
    require_rate,
)


@dataclass
class BagMapping:
    """How a rosbag2 recording maps onto a ``PccModel`` of ``robot`` (extensible or not, under
    ``gravity`` [m/s^2]):

    * ``state_topic``: a sensor_msgs/JointState topic; ``joints`` names its entries that are the
      model's coordinates q, in q's order [rad, m] (empty: the joints of ``to_urdf(model)``, as
      this project's bags name them, mapped back through ``multibody_projection``; then
      ``commands`` must be given: this project's bags record no generalized force);
    * ``command_topic``: the commanded generalized forces tau [N m, N], a JointState's
      ``effort`` or a continuum_drake_msgs/NamedVector's ``values``; ``commands`` names its
      entries in q's order (empty: ``joints``' names);
    * both are resampled at ``rate`` [Hz] over the times both cover (the state linearly, the
      command held), stamped by their headers;
    * the fit: ``parameters`` (``SECTION_PARAMETERS``; empty: all that apply),
      ``fit_torque_scale``, the Savitzky-Golay ``window`` and ``order``, ``confidence``."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    extensible: bool = False
    gravity: list[float] = field(default_factory=lambda: [0.0, 0.0, -9.81])
    state_topic: str = "/joint_states"
    joints: list[str] = field(default_factory=list)
    command_topic: str = "/commands"
    commands: list[str] = field(default_factory=list)
    rate: float = 100.0
    parameters: list[str] = field(default_factory=list)
    fit_torque_scale: bool = True
    window: int = 31
    order: int = 4
    confidence: float = 0.95

    def __post_init__(self):
        require_fields(self)
        require_instance("robot", self.robot, RobotConfig)
        require_bool("extensible", self.extensible)
        if len(self.gravity) != 3:
            raise ValueError(f"gravity must have 3 entries [m/s^2], got {self.gravity!r}")
        for name in ("state_topic", "command_topic"):
            topic = getattr(self, name)
            if not isinstance(topic, str) or not topic.startswith("/"):
                raise ValueError(f"{name} must be a topic like '/joint_states', got {topic!r}")
        require_rate("rate", self.rate)
        for name in self.parameters:
            if name not in SECTION_PARAMETERS:
                raise ValueError(f"parameters must name some of {SECTION_PARAMETERS}, got {name!r}")
        require_bool("fit_torque_scale", self.fit_torque_scale)
        require_int("window", self.window, 3)
        require_int("order", self.order, 2)
        require("confidence", self.confidence, lambda x: 0 < x < 1, "a number in (0, 1)")

    def model(self) -> PccModel:
        """The ``PccModel`` whose coordinates the recording holds (its stiffness and damping are
        the starting values the fit replaces)."""
        return self.robot.model(gravity=tuple(self.gravity), extensible=self.extensible)


@dataclass
class BagLog:
    """What ``read_bag_log`` returns: uniformly resampled ``times`` (T,) [s from the first
    sample], ``q`` (T, nq), ``tau`` (T, nq), and the ``start_ns`` stamp of times[0]."""

    times: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    start_ns: int


def _series(directory: str, topic: str, names: list[str], field_of: dict) -> tuple:
    """(stamps [ns] (n,), values (n, len(names))) of ``topic``'s entries ``names``."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    stamps, rows = [], []
    try:
        reader = AnyReader([Path(directory)], default_typestore=ros_types.typestore())
        reader.open()
    except (AnyReaderError, OSError) as error:  # a missing folder is a FileNotFoundError
        raise ValueError(f"bag {directory!r} does not read as a rosbag2 folder: {error}") from None
    try:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:
            topics = sorted({c.topic for c in reader.connections})
            raise ValueError(f"topic {topic!r} is not in the bag {directory!r} (it has {topics})")
        typename = connections[0].msgtype
        if typename not in field_of:
            raise ValueError(
                f"topic {topic!r} is a {typename}; it must be one of {sorted(field_of)}"
            )
        for connection, _, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            labels = list(message.name if typename == ros_types.JOINT_STATE else message.names)
            values = np.asarray(getattr(message, field_of[typename]), dtype=float)
            missing = [n for n in names if n not in labels]
            if missing:
                raise ValueError(f"topic {topic!r} has no entries {missing} (it has {labels})")
            if len(values) != len(labels):
                continue  # a message without this field (e.g. no effort)
            index = [labels.index(n) for n in names]
            stamp = message.header.stamp
            stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
            rows.append(values[index])
    finally:
        reader.close()
    if len(stamps) < 3:
        raise ValueError(f"topic {topic!r} has {len(stamps)} usable messages; at least 3 needed")
    order = np.argsort(stamps, kind="stable")
    return np.asarray(stamps)[order], np.asarray(rows)[order]


def read_bag_log(directory: str, mapping: BagMapping) -> BagLog:
    """The coordinates and commands of ``mapping`` in the rosbag2 folder ``directory``, on one
    uniform time grid (``ValueError`` naming a missing topic or entry)."""
    require_instance("mapping", mapping, BagMapping)
    from continuum_drake.data.recorder import urdf_joint_names
    from continuum_drake.pcc.multibody_chain import multibody_projection

    model = mapping.model()
    own = not mapping.joints
    joints = urdf_joint_names(model) if own else list(mapping.joints)
    if not own and len(joints) != model.nq:
        raise ValueError(f"joints must name the model's {model.nq} coordinates, got {len(joints)}")
    commands = list(mapping.commands) or joints
    if own and not mapping.commands:
        raise ValueError("commands must name the command entries when joints is empty")
    if len(commands) != model.nq:
        raise ValueError(f"commands must name {model.nq} entries, got {len(commands)}")
    state_t, state = _series(
        directory, mapping.state_topic, joints, {ros_types.JOINT_STATE: "position"}
    )
    command_t, command = _series(
        directory,
        mapping.command_topic,
        commands,
        {ros_types.JOINT_STATE: "effort", ros_types.NAMED_VECTOR: "values"},
    )
    if own:  # the URDF's coordinates back to q
        P, p0 = multibody_projection(model)
        state = np.linalg.lstsq(P, (state - p0).T, rcond=None)[0].T
    start, end = max(state_t[0], command_t[0]), min(state_t[-1], command_t[-1])
    if end <= start:
        raise ValueError("the state and command topics do not overlap in time")
    # Seconds from the start (stamps of 1e18 ns have no sub-microsecond float resolution).
    state_s, command_s = (state_t - start) * 1e-9, (command_t - start) * 1e-9
    step = 1.0 / mapping.rate
    grid = step * np.arange(int(np.floor((end - start) * 1e-9 / step + 1e-9)) + 1)
    q = np.column_stack([np.interp(grid, state_s, state[:, k]) for k in range(model.nq)])
    held = np.searchsorted(command_s, grid + 1e-9 * step, side="right") - 1
    held = np.clip(held, 0, len(command_s) - 1)
    return BagLog(grid, q, command[held], int(start))


def identify_from_bag(directory: str, mapping: BagMapping) -> tuple[IdentificationResult, BagLog]:
    """(the fit, the resampled log) of ``mapping``'s model to the recording in ``directory``."""
    log = read_bag_log(directory, mapping)
    result = identify_section_parameters(
        mapping.model(),
        log.times,
        log.q,
        log.tau,
        fit_torque_scale=mapping.fit_torque_scale,
        window=mapping.window,
        order=mapping.order,
        confidence=mapping.confidence,
        parameters=tuple(mapping.parameters) or None,
    )
    return result, log


def simulate_fitted(
    model: PccModel, log: BagLog, scales: Optional[np.ndarray] = None
) -> np.ndarray:
    """(T, nq) q of ``model`` from the log's first state (at rest) under its tau (times the
    per-coordinate torque ``scales``) held between samples: the discrete ``PccPlant`` (its
    semi-implicit step, half the log's period or 1 ms at most) in Drake."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from continuum_drake.pcc import PccPlant

    tau = log.tau * (1.0 if scales is None else scales)
    period = float(log.times[1] - log.times[0])
    builder = DiagramBuilder()
    plant = builder.AddSystem(PccPlant(model, time_step=min(0.5 * period, 1e-3)))
    source = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(log.times, tau.T))
    )
    builder.Connect(source.get_output_port(), plant.GetInputPort("tau"))
    logger = LogVectorOutput(plant.GetOutputPort("q"), builder, period)
    simulator = Simulator(builder.Build())
    context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    context.SetDiscreteState(np.concatenate([log.q[0], np.zeros(model.nq)]))
    simulator.AdvanceTo(float(log.times[-1]))
    q = logger.FindLog(simulator.get_context()).data().T
    return q[: len(log.times)]


def write_identification(
    out: str, mapping: BagMapping, result: IdentificationResult, log: BagLog
) -> dict[str, Any]:
    """Write ``robot.yaml`` (``RobotConfig`` with the fitted sections: a configuration's
    ``robot:`` block), ``identification.json`` (values, confidence half-widths, residual) and
    ``fit.png`` (the fitted model's q under the recorded tau against the recorded q); returns
    the JSON's dictionary. Every file is written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from continuum_drake.config_io import save_config
    from continuum_drake.outputs import save_figure_atomic, write_text_atomic

    os.makedirs(out, exist_ok=True)
    model = mapping.model()
    fitted = result.section_params(model)
    robot = RobotConfig(
        preset=mapping.robot.preset,
        segments_per_section=mapping.robot.segments_per_section,
        joint_placement=mapping.robot.joint_placement,
        section_params=[SectionConfig.of(s) for s in fitted],
    )
    write_text_atomic(os.path.join(out, "robot.yaml"), save_config(robot))
    fit_model = PccModel(
        fitted,
        model.segments_per_section,
        extensible=model.extensible,
        gravity=model.gravity,
        joint_placement=model.joint_placement,
    )
    scales = np.ones(model.nq)  # each section's torque scale on its coordinates
    n = model.segments_per_section
    for i, section in enumerate(result.sections):
        joints = list(range(i * n, (i + 1) * n))
        coordinates = list(model.u_index[joints]) + list(model.v_index[joints])
        coordinates += [model.s_index[i]] if model.extensible else []
        scales[coordinates] = section.values.get("torque_scale", 1.0)
    simulated = simulate_fitted(fit_model, log, scales)
    error = simulated - log.q
    summary = {
        "sections": [
            {"values": s.values, "half_widths": s.half_widths, "confidence": s.confidence}
            for s in result.sections
        ],
        "rms_residual": result.rms_residual,
        "samples": result.samples,
        "simulated_rms_q_error": float(np.sqrt(np.mean(error**2))),
        "recorded_rms_q": float(np.sqrt(np.mean((log.q - log.q.mean(axis=0)) ** 2))),
        "duration_s": float(log.times[-1]),
    }
    write_text_atomic(os.path.join(out, "identification.json"), json.dumps(summary, indent=2))
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    worst = np.argsort(-np.ptp(log.q, axis=0))[:3]
    for k in worst:
        (line,) = axes[0].plot(log.times, log.q[:, k], label=f"recorded q[{k}]")
        axes[0].plot(
            log.times, simulated[:, k], "--", color=line.get_color(), label=f"fitted q[{k}]"
        )
    axes[0].set_ylabel("q [rad or m]")
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].plot(log.times, np.sqrt(np.mean(error**2, axis=1)))
    axes[1].set_ylabel("RMS q error, fitted - recorded [rad or m]")
    axes[1].set_xlabel("time [s]")
    fig.suptitle("The fitted model under the recorded commands against the recorded motion")
    fig.tight_layout()
    save_figure_atomic(fig, os.path.join(out, "fit.png"), dpi=110)
    plt.close(fig)
    return summary


__all__ = [
    "BagLog",
    "BagMapping",
    "identify_from_bag",
    "read_bag_log",
    "simulate_fitted",
    "write_identification",
]
