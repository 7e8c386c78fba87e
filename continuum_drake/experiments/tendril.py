"""The tendon-driven Tendril's runs (docs/tendons.md; ``diagrams/tendril.py``, ``make bench``):
statics against MuJoCo, tension against shape, displacement against tension control under a tip
load, friction hysteresis and the real-time factor."""

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Optional

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from continuum_drake.data.run_recording import AddRunRecorder
from continuum_drake.pcc.loads import TipForce
from continuum_drake.robot import RobotConfig
from continuum_drake.simulation import run_diagram
from continuum_drake.tendons import (
    AddTendril,
    AddTendrilSlave,
    TendonGeometry,
    TendrilConfig,
    holding_tensions,
)
from continuum_drake.tendons.statics import MujocoTendonTwin, static_shape
from continuum_drake.validation import (
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
)

if TYPE_CHECKING:
    from continuum_drake.kmf.tendril_inspection import TendrilInspectionConfig

MODULE_RACKS = (
    ((0.3, 1.6, 0.8), (0.9, 0.0, 0.6)),
    ((0.3, 1.6, 0.8), (-0.9, 0.0, 0.6)),
    ((1.6, 0.3, 0.5), (0.0, 0.9, 1.1)),
    ((1.6, 0.3, 0.5), (0.0, -0.9, 0.3)),
)
"""The racks of the inspection figure's module interior, (size, centre) [m] (drawn only: whole-arm
contact is not simulated here)."""

HOLD_BENDS = (0.6, 0.0, 0.0, 0.8, -0.5, 0.3)
"""The shape the tip-load runs hold (U, V per section [rad]): the proximal section bent in one
plane, the others out of it."""


@dataclass
class TendrilStudy:
    """The settings of ``diagrams/tendril.py``."""

    tendril: TendrilConfig = field(default_factory=TendrilConfig)
    statics_sets: int = 20
    """Random tension sets of the MuJoCo comparison."""
    max_tension: float = 1.0
    """Largest tension of those sets [N] (uniform in [0, max_tension])."""
    seed: int = 0
    tip_load: float = 0.01
    """Tip force of the load runs [N], along the base's x."""
    load_duration: float = 30.0
    """Length of each load run [s] (the load comes on half way)."""
    friction: float = 0.15
    """Capstan coefficient of the hysteresis run (beside a frictionless one)."""
    hysteresis_period: float = 40.0
    """Period of the tension cycle of the hysteresis run [s]."""
    hysteresis_peak: float = 2.0
    """Largest tension of that cycle [N]."""
    inspection_points: int = 4
    """Points of the KMF inspection run (``kmf_inspection``)."""
    inspection_seed: int = 0
    quick: bool = False

    def __post_init__(self) -> None:
        require_fields(self)
        require_int("statics_sets", self.statics_sets, 1)
        require_positive("max_tension", self.max_tension)
        require_int("seed", self.seed, 0)
        require_nonnegative("tip_load", self.tip_load)
        require_positive("load_duration", self.load_duration)
        require_nonnegative("friction", self.friction)
        require_positive("hysteresis_period", self.hysteresis_period)
        require_positive("hysteresis_peak", self.hysteresis_peak)
        require_int("inspection_points", self.inspection_points, 1)
        require_int("inspection_seed", self.inspection_seed, 0)

    @classmethod
    def quick_study(cls) -> "TendrilStudy":
        """Three tension sets, short runs and one inspection point."""
        return cls(
            statics_sets=3,
            load_duration=3.0,
            hysteresis_period=8.0,
            inspection_points=1,
            quick=True,
        )


def statics_against_mujoco(
    config: Optional[TendrilConfig] = None, sets: int = 20, max_tension: float = 1.0, seed: int = 0
) -> dict[str, Any]:
    """Static tip positions of the routing model (``static_shape``) and of MuJoCo's spatial
    tendons (``MujocoTendonTwin``) under the same ``sets`` random tension sets (uniform in
    [0, ``max_tension``] N). Returns {"errors": tip differences over the robot's length,
    "largest", "largest_bend_rad": the largest section bend reached}."""
    config = TendrilConfig() if config is None else config
    model = config.model()
    geometry = TendonGeometry(model, config.routing)
    twin = MujocoTendonTwin(geometry)
    rng = np.random.default_rng(seed)
    length = sum(s.length for s in model.sections)
    errors, bends = [], []
    for _ in range(sets):
        tensions = rng.uniform(0.0, max_tension, geometry.num_tendons)
        ours, theirs = static_shape(geometry, tensions), twin.static_shape(tensions)
        errors.append(np.linalg.norm(model.tip_position(ours) - twin.tip_position(theirs)) / length)
        bends.append(np.abs(model.section_bends(ours)).max())
    return {
        "errors": np.array(errors),
        "largest": float(max(errors)),
        "largest_bend_rad": float(max(bends)),
    }


def tension_sweep(
    config: Optional[TendrilConfig] = None, tendon: int = -3, peak: float = 1.0, points: int = 11
) -> dict[str, Any]:
    """Static shapes as one tendon's tension rises from 0 to ``peak`` [N] (the others slack):
    {"tensions" (points,), "bends" (points, N, 2) [rad], "backbones" (points, S + 1, 3) [m],
    "tendon": its index, "section": the section it is anchored at}. The default is the distal
    section's first tendon: its pull bends the proximal sections too (coupling)."""
    config = TendrilConfig() if config is None else config
    model = config.model()
    geometry = TendonGeometry(model, config.routing)
    tendon = int(np.arange(geometry.num_tendons)[tendon])
    tensions = np.linspace(0.0, peak, points)
    bends, backbones, q = [], [], None
    for t in tensions:
        command = np.zeros(geometry.num_tendons)
        command[tendon] = t
        q = static_shape(geometry, command, q)
        bends.append(model.section_bends(q))
        backbones.append(model.backbone_points(q))
    return {
        "tensions": tensions,
        "bends": np.array(bends),
        "backbones": np.array(backbones),
        "tendon": tendon,
        "section": int(geometry.tendon_section[tendon]),
    }


def _record(builder, label, robot):
    """Inside ``data.run_recording.recording_runs`` (a script's ``--bag``): record the run."""
    AddRunRecorder(
        builder,
        label,
        robot.model,
        robot.plant.GetOutputPort("state"),
        {name: robot.actuation.GetOutputPort(name) for name in ("tensions", "motor_positions")},
        {
            "tensions": ["N"] * robot.actuation.geometry.num_tendons,
            "motor_positions": ["m"] * robot.actuation.geometry.num_tendons,
        },
    )


def tip_load_response(
    control: str, config: Optional[TendrilConfig] = None, load: float = 0.05, duration: float = 12.0
) -> dict[str, Any]:
    """The Tendril slave (``AddTendrilSlave`` under ``control``) holding ``HOLD_BENDS`` while a
    tip force ``load`` [N] along the base's x comes on at half of ``duration`` [s]. Returns
    {"times" [s], "bends" (T, N, 2) [rad], "tip" (T, 3) [m], "tensions" (T, tendons) [N],
    "tip_deflection_m": the tip's move from just before the load to the end,
    "real_time_factor"}."""
    base = TendrilConfig() if config is None else config
    config = replace(base, control=control)
    builder = DiagramBuilder()
    robot = AddTendrilSlave(builder, config)
    command = builder.AddNamedSystem("command", ConstantVectorSource(np.array(HOLD_BENDS)))
    builder.Connect(command.get_output_port(), robot.command_input())
    start = duration / 2
    load_system = builder.AddNamedSystem(
        "tip_load", TipForce(robot.model, (load, 0.0, 0.0), start_time=start)
    )
    builder.Connect(robot.plant.GetOutputPort("state"), load_system.GetInputPort("state"))
    builder.Connect(
        load_system.GetOutputPort("generalized_force"), robot.plant.GetInputPort("external_forces")
    )
    period = 0.02
    bends = LogVectorOutput(robot.plant.GetOutputPort("section_bends"), builder, period)
    tip = LogVectorOutput(robot.plant.GetOutputPort("tip_position"), builder, period)
    tensions = LogVectorOutput(robot.actuation.GetOutputPort("tensions"), builder, period)
    _record(builder, f"tendril_tip_load_{control}", robot)
    run = run_diagram(builder.Build(), duration)
    context = run.simulator.get_context()
    times = bends.FindLog(context).sample_times()
    tips = tip.FindLog(context).data().T
    before = np.searchsorted(times, start) - 1
    return {
        "times": times,
        "bends": bends.FindLog(context).data().T.reshape(len(times), -1, 2),
        "tip": tips,
        "tensions": tensions.FindLog(context).data().T,
        "tip_deflection_m": float(np.linalg.norm(tips[-1] - tips[before])),
        "real_time_factor": run.real_time_factor,
    }


def friction_hysteresis(
    friction: float,
    period: float = 40.0,
    peak: float = 2.0,
    pretension: float = 0.2,
    config: Optional[TendrilConfig] = None,
) -> dict[str, Any]:
    """The first section of ``config``'s Tendril (default ``TendrilConfig()``; its routing and
    plant step) alone, tension control, no controller: tendon 0's tension goes from
    ``pretension`` up to ``peak`` [N] and back over ``period`` [s] (triangle), the other
    tendons held at ``pretension``, with capstan ``friction``. Returns {"tensions" [N],
    "bends" [rad] (the bend towards tendon 0), "times" [s]}: with friction the loading and
    unloading curves part (the tendon slides one way, then the other)."""
    require_nonnegative("friction", friction)
    base = TendrilConfig() if config is None else config
    robot_config = replace(base.robot, num_sections=1)
    config = replace(base, robot=robot_config, routing=replace(base.routing, friction=friction))
    builder = DiagramBuilder()
    robot = AddTendril(builder, config)
    n = robot.actuation.geometry.num_tendons
    low, high = np.full(n, pretension), np.full(n, pretension)
    high[0] = peak
    profile = PiecewisePolynomial.FirstOrderHold(
        [0.0, period / 2, period], np.stack([low, high, low], axis=1)
    )
    source = builder.AddNamedSystem("tensions", TrajectorySource(profile))
    builder.Connect(source.get_output_port(), robot.command_input())
    bends = LogVectorOutput(robot.plant.GetOutputPort("section_bends"), builder, period / 400)
    applied = LogVectorOutput(source.get_output_port(), builder, period / 400)
    _record(builder, f"tendril_hysteresis_mu{friction:g}", robot)
    context = run_diagram(builder.Build(), period).simulator.get_context()
    log = bends.FindLog(context)
    # tendon 0 sits on the disk's +x: it bends the section towards +x, a positive V
    return {
        "times": log.sample_times(),
        "tensions": applied.FindLog(context).data()[0],
        "bends": log.data()[1],
    }


def real_time_factors(
    config: Optional[TendrilConfig] = None, duration: float = 10.0
) -> dict[str, float]:
    """Real-time factors of ``duration`` [s] of the Tendril: the robot under constant tensions
    (its holding tensions of ``HOLD_BENDS``; tension control), the slave (with its controller),
    and the same ``PccPlant`` alone under the constant generalized force those tensions give (the
    reference: what the tendons cost)."""
    config = TendrilConfig() if config is None else config
    model = config.model()
    geometry = TendonGeometry(model, config.routing)
    q = model.constant_curvature(np.array(HOLD_BENDS))
    tensions, _ = holding_tensions(geometry, q, 0.5)
    force = geometry.evaluate(q, np.zeros(model.nq), tensions)["generalized_force"]

    def run(kind):
        builder = DiagramBuilder()
        if kind == "plant":
            from continuum_drake.pcc import PccPlant

            plant = builder.AddSystem(PccPlant(model, time_step=config.time_step))
            source = builder.AddSystem(ConstantVectorSource(force))
            builder.Connect(source.get_output_port(), plant.GetInputPort("tau"))
        else:
            robot = (AddTendril if kind == "robot" else AddTendrilSlave)(builder, config)
            value = tensions if kind == "robot" else np.array(HOLD_BENDS)
            source = builder.AddSystem(ConstantVectorSource(value))
            builder.Connect(source.get_output_port(), robot.command_input())
        simulator = Simulator(builder.Build())
        simulator.Initialize()
        wall = time.perf_counter()
        simulator.AdvanceTo(duration)
        return duration / (time.perf_counter() - wall)

    rates = {kind: [] for kind in ("robot", "slave", "plant")}
    for _ in range(3):  # interleaved, best of three (the machine's speed varies)
        for kind in rates:
            rates[kind].append(run(kind))
    return {kind: max(values) for kind, values in rates.items()}


__all__ = [
    "HOLD_BENDS",
    "kmf_inspection",
    "teleoperation_experiment_3",
    "TendrilStudy",
    "friction_hysteresis",
    "real_time_factors",
    "statics_against_mujoco",
    "tension_sweep",
    "tip_load_response",
]


def kmf_inspection(
    config: Optional["TendrilInspectionConfig"] = None, count: int = 4, seed: int = 0
) -> dict[str, Any]:
    """KMF inspecting with the Tendril (4.3.3): ``count`` reachable inspection points
    (``kmf.tendril_inspection.inspection_points``, ``seed``) unless ``config`` gives its own.
    Returns {"points", "reached" (how many), "times" [s], "task" (T, 5), "goal_index" (T,),
    "tip_errors_mm" and "view_offsets" (each point's tip distance from its viewpoint [mm] and
    target bearing as a fraction of the image width, settled: at the end of the pause after
    reaching it; NaN for a point not reached), "backbones" (per reached point, (S + 1, 3) [m]),
    "median_tip_error_mm", "largest_view_offset", "explorations", "real_time_factor"}."""
    from pydrake.systems.framework import DiagramBuilder as _Builder

    from continuum_drake.kmf.tendril_inspection import (
        ENDOSCOPE,
        MakeTendrilInspectionDiagram,
        TendrilInspectionConfig,
        inspection_points,
    )

    config = TendrilInspectionConfig() if config is None else config
    if not config.points:
        config = replace(config, points=inspection_points(config.tendril.model(), count, seed))
    builder = _Builder()
    loop = builder.AddNamedSystem("tendril_inspection", MakeTendrilInspectionDiagram(config))
    period = 0.1
    task = LogVectorOutput(loop.GetOutputPort("task"), builder, period)
    goal = LogVectorOutput(loop.GetOutputPort("goal_index"), builder, period)
    state = LogVectorOutput(loop.GetOutputPort("state"), builder, period)
    model = loop.GetSubsystemByName("tendril").model
    controller = loop.GetSubsystemByName("kmf")
    view = loop.GetSubsystemByName("inspection_view")
    AddRunRecorder(
        builder,
        f"tendril_kmf_inspection_{len(config.points)}points",
        model,
        loop.GetOutputPort("state"),
        {name: loop.GetOutputPort(name) for name in ("task", "goal_index", "motor_positions")},
        {
            "task": ["m"] * 5,
            "motor_positions": ["m"] * loop.GetOutputPort("motor_positions").size(),
        },
    )

    finished = []

    def done(simulator):  # every point reached, and settled after the last
        context = controller.GetMyContextFromRoot(simulator.get_context())
        if controller.GetOutputPort("goal_index").Eval(context)[0] < len(config.points):
            return False
        finished.append(context.get_time())
        return context.get_time() >= finished[0] + config.params.settle_time + 2 * period

    run = run_diagram(builder.Build(), config.duration, stop=done)
    context = run.simulator.get_context()
    times = goal.FindLog(context).sample_times()
    index = goal.FindLog(context).data()[0]
    tasks = task.FindLog(context).data().T
    states = state.FindLog(context).data().T
    camera = ENDOSCOPE
    width = 2 * np.tan(camera.fov_y / 2) * camera.width / camera.height
    errors, offsets, backbones = [], [], []
    for k, point in enumerate(config.points):
        after = np.flatnonzero(index >= k + 1)
        if not len(after):
            errors.append(np.nan)
            offsets.append(np.nan)
            continue
        settled = min(
            np.searchsorted(times, times[after[0]] + config.params.settle_time), len(times) - 1
        )
        q = states[settled, : model.nq]
        errors.append(1e3 * np.linalg.norm(model.tip_position(q) - np.asarray(point.viewpoint)))
        # the view of this point's target (the task has moved on to the next one's)
        bearing = view.view(q, np.asarray(point.target))
        facing = np.all(np.abs(bearing) < np.pi / 2)
        offsets.append(np.abs(np.tan(bearing)).max() / width if facing else np.inf)
        backbones.append(model.backbone_points(q))
    errors, offsets = np.array(errors), np.array(offsets)
    reached = int(np.sum(np.isfinite(errors)))
    return {
        "points": config.points,
        "reached": reached,
        "times": times,
        "task": tasks,
        "goal_index": index,
        "tip_errors_mm": errors,
        "view_offsets": offsets,
        "backbones": backbones,
        "median_tip_error_mm": float(np.nanmedian(errors)) if reached else float("nan"),
        "largest_view_offset": float(np.nanmax(offsets)) if reached else float("nan"),
        "explorations": controller.explorations(controller.GetMyContextFromRoot(context)),
        "real_time_factor": run.real_time_factor,
    }


def teleoperation_experiment_3(
    control: str = "displacement", one_way_delay: float = 0.1, duration: Optional[float] = None
) -> dict[str, Any]:
    """Experiment 3 of 2.2.9 (the unknown plane beside the slave; the operator sweeps the
    master's distal section) with the 3-section Tendril as the slave under ``control``, over the
    direct channel with ``one_way_delay`` [s] each way (``duration`` [s]: default the
    experiment's). Returns the run's summary (``experiments.teleoperation.summarize``: the
    inferred obstacle direction's error, the share of the felt impulse while the slave touches,
    the largest felt and contact forces) with "real_time_factor"."""
    from continuum_drake.experiments.teleoperation import experiment_config, run_config
    from continuum_drake.tendons import TendonDrive

    config = experiment_config(
        "unknown_obstacle",
        one_way_delay,
        duration,
        slave="tendril",
        robot=RobotConfig(preset="tendril3", segments_per_section=4),
        tendons=TendonDrive(control=control),
    )
    return dict(run_config(config).summary)
