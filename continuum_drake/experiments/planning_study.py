"""Fig. 2.14's situation and a planner comparison on the 3-section OctArm (2.3.3).

``figure_case`` is two configurations of the arm with obstacles between them, planned and
executed; ``run_planning_study`` plans ``PlanningStudy.pairs`` random collision-free start/goal
pairs in the cluttered scene with every planner (the same pairs for each) and, optionally,
executes each path on ``PccPlant``.
"""

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Optional

import numpy as np
from numpy.typing import ArrayLike
from pydrake.trajectories import PiecewisePolynomial

from continuum_drake.contact import (
    ContactScene,
    ObstacleConfig,
    surface_contact_params,
    surface_scene,
)
from continuum_drake.data.run_recording import AddRunRecorder
from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel
from continuum_drake.planning import (
    PLANNERS,
    CollisionScene,
    Execution,
    Obstacle,
    PlannedPath,
    PlannerConfig,
    PlanningError,
    execute_path,
    plan_path,
    planning_bounds,
    section_to_joint,
    time_parameterize,
)
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
)

if TYPE_CHECKING:
    from continuum_drake.slave import SurfaceParams


def planning_model() -> PccModel:
    """The extensible 3-section OctArm, 2 segments per section, hanging (15 coordinates)."""
    return PccModel(OCTARM, 2, extensible=True)


def cluttered_scene() -> list[Obstacle]:
    """Seven obstacles in the arm's workspace (base frame, z along the straight arm): a ball
    on the straight arm's axis, four balls around it and two posts."""
    balls = [
        (0.07, (0.0, 0.0, 0.45)),
        (0.06, (0.25, 0.2, 0.3)),
        (0.06, (-0.25, -0.2, 0.3)),
        (0.06, (0.2, -0.25, 0.4)),
        (0.06, (-0.2, 0.25, 0.4)),
    ]
    posts = [(0.32, 0.0), (-0.32, 0.0)]
    return [Obstacle("sphere", [r], list(p)) for r, p in balls] + [
        Obstacle("box", [0.05, 0.05, 0.4], [x, y, 0.2]) for x, y in posts
    ]


def figure_case(model: PccModel) -> tuple[list[Obstacle], np.ndarray, np.ndarray]:
    """(obstacles, start, goal) of Fig. 2.14's situation in section coordinates: the arm bent
    to one side (-x), then to the other (+x), with a ball on the straight arm's axis between
    them (so the direct sweep through straight collides) and a post on one flank."""
    lengths = [s.length for s in model.sections]
    start = np.ravel([[0.0, -0.5, s] for s in lengths])
    goal = np.ravel([[0.0, 0.5, s] for s in lengths])
    obstacles = [
        Obstacle("sphere", [0.08], [0.0, 0.0, 0.45]),
        Obstacle("box", [0.05, 0.05, 0.6], [0.0, 0.2, 0.3]),
    ]
    return obstacles, start, goal


@dataclass
class PlanningStudy:
    """Settings of the planner comparison."""

    pairs: int = 50
    """Random start/goal pairs (the same for every planner)."""
    planners: list[str] = field(default_factory=lambda: list(PLANNERS))
    space: str = "joint"
    """Planning space ("joint" or "section")."""
    time_limit: float = 5.0
    """Per query [s]."""
    seed: int = 0
    """Seed of the pairs and of the planners."""
    execute: bool = True
    """Play every path on ``PccPlant`` and check the executed motion."""
    velocity_limit: float = 0.5
    """Per coordinate [rad/s or m/s]."""
    acceleration_limit: float = 1.0
    """Per coordinate [rad/s^2 or m/s^2]."""
    padding: float = 0.01
    """Margin [m] the planner keeps from the obstacles (for the execution's tracking error); the
    executed motion is checked against the obstacles themselves."""
    quick: bool = False
    """A short check run (the report gives it no verdict)."""

    def __post_init__(self):
        require_fields(self)
        require_int("pairs", self.pairs, 1)
        for i, name in enumerate(self.planners):
            require_choice(f"planners[{i}]", name, PLANNERS)
        require_positive("time_limit", self.time_limit)
        require_int("seed", self.seed, 0)
        require_positive("velocity_limit", self.velocity_limit)
        require_positive("acceleration_limit", self.acceleration_limit)
        require_nonnegative("padding", self.padding)

    @classmethod
    def quick_study(cls) -> "PlanningStudy":
        return cls(pairs=3, time_limit=2.0, quick=True)

    def planner_config(self, planner: str, seed: int) -> PlannerConfig:
        return PlannerConfig(
            planner=planner, space=self.space, time_limit=self.time_limit, seed=seed
        )


def random_free_pairs(
    scene: CollisionScene,
    config: PlannerConfig,
    count: int,
    rng: np.random.Generator,
    min_distance: float = 0.5,
    max_draws: int = 100000,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` (start, goal) pairs of ``config.space``, uniform in its bounds, both collision
    free and at least ``min_distance`` apart (joint-space norm). ValueError after ``max_draws``
    draws without enough (a scene or padding that leaves too little free space)."""
    low, high = planning_bounds(scene.model, config)
    to_joint = (
        (lambda x: x) if config.space == "joint" else (lambda x: section_to_joint(scene.model, x))
    )
    pairs = []
    for _ in range(max_draws):
        if len(pairs) == count:
            return pairs
        a, b = rng.uniform(low, high), rng.uniform(low, high)
        if (
            np.linalg.norm(to_joint(a) - to_joint(b)) >= min_distance
            and scene.is_free(to_joint(a))
            and scene.is_free(to_joint(b))
        ):
            pairs.append((a, b))
    if len(pairs) == count:
        return pairs
    raise ValueError(
        f"only {len(pairs)} of {count} free start/goal pairs in {max_draws} draws: "
        f"the obstacles (with padding {scene.padding} m) leave too little free space"
    )


def run_one(
    scene: CollisionScene,
    start: np.ndarray,
    goal: np.ndarray,
    config: PlannerConfig,
    study: PlanningStudy,
    executed_scene: Optional[CollisionScene] = None,
) -> dict[str, Any]:
    """One row of the study: the planner's outcome in ``scene`` and, with ``study.execute``, the
    execution's, checked in ``executed_scene`` (default ``scene``)."""
    row = {
        "planner": config.planner,
        "success": False,
        "planning_time_ms": math.nan,
        "path_length": math.nan,
        "waypoints": 0,
        "tracking_error": math.nan,
        "clearance_m": math.nan,
        "executed_free": None,
    }
    try:
        path = plan_path(scene, start, goal, config)
    except PlanningError as error:
        row["error"] = str(error)
        return row
    row.update(
        success=True,
        planning_time_ms=1e3 * path.planning_time,
        path_length=path.length,
        waypoints=len(path.waypoints),
    )
    if study.execute:
        run = execute_path(
            scene if executed_scene is None else executed_scene,
            time_parameterize(path.joint_waypoints, study.velocity_limit, study.acceleration_limit),
        )
        row.update(
            tracking_error=run.tracking_error,
            clearance_m=run.min_clearance,
            executed_free=run.collision_free,
        )
    return row


def run_planning_study(
    study: Optional[PlanningStudy] = None, progress: Optional[Callable[[str], Any]] = None
) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """Plan (and execute) ``study.pairs`` random pairs with every planner in the cluttered
    scene. Returns (rows, summary {planner: figures})."""
    study = PlanningStudy() if study is None else study
    model = planning_model()
    scene = CollisionScene(model, cluttered_scene(), padding=study.padding)
    obstacles_only = CollisionScene(model, cluttered_scene())
    rng = np.random.default_rng(study.seed)
    pairs = random_free_pairs(scene, study.planner_config(PLANNERS[0], 0), study.pairs, rng)
    rows = []
    for planner in study.planners:
        for k, (start, goal) in enumerate(pairs):
            row = run_one(
                scene,
                start,
                goal,
                study.planner_config(planner, study.seed + k),
                study,
                obstacles_only,
            )
            row["pair"] = k
            rows.append(row)
            if progress is not None:
                progress(
                    f"{planner}: pair {k + 1}/{len(pairs)} {'ok' if row['success'] else 'failed'}"
                )
    return rows, summarize(rows, study.planners)


def summarize(rows: Sequence[dict[str, Any]], planners: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per planner: success rate, median planning time [ms], median path length, worst executed
    tracking error, smallest executed clearance [m], all executions collision free."""
    summary = {}
    for planner in planners:
        mine = [r for r in rows if r["planner"] == planner]
        done = [r for r in mine if r["success"]]
        executed = [r for r in done if r["executed_free"] is not None]
        summary[planner] = {
            "success_rate": len(done) / len(mine) if mine else math.nan,
            "median_planning_time_ms": float(np.median([r["planning_time_ms"] for r in done]))
            if done
            else math.nan,
            "median_path_length": float(np.median([r["path_length"] for r in done]))
            if done
            else math.nan,
            "max_tracking_error": max((r["tracking_error"] for r in executed), default=math.nan),
            "min_clearance_m": min((r["clearance_m"] for r in executed), default=math.nan),
            "executions_free": all(r["executed_free"] for r in executed) if executed else None,
        }
    return summary


def plan_figure_case(
    study: Optional[PlanningStudy] = None, planner: str = "RRTConnect"
) -> tuple[CollisionScene, PlannedPath, PiecewisePolynomial, Execution]:
    """Fig. 2.14's case planned in section space (``study.padding`` from the obstacles) and
    executed: (scene, path, trajectory, execution)."""
    study = PlanningStudy() if study is None else study
    model = planning_model()
    obstacles, start, goal = figure_case(model)
    scene = CollisionScene(model, obstacles)
    config = replace(study.planner_config(planner, study.seed), space="section")
    path = plan_path(CollisionScene(model, obstacles, padding=study.padding), start, goal, config)
    trajectory = time_parameterize(
        path.joint_waypoints, study.velocity_limit, study.acceleration_limit
    )
    return scene, path, trajectory, execute_path(scene, trajectory)


def surface_obstacle(
    surface: "SurfaceParams", offset: float = 0.0, extent: float = 2.0
) -> Obstacle:
    """The solid behind a teleoperation ``SurfaceParams`` plane (normal along an axis) as a box
    obstacle ``extent`` [m] on a side, its face ``offset`` [m] behind the plane (the plane's
    contact acts on backbone points, the checker on the segments' cylinders: an offset of the
    largest radius makes the two agree for the backbone): ``contact.surface_scene``'s box."""
    (box,) = surface_scene(surface, offset, extent).obstacles
    return Obstacle("box", list(box.size), list(box.position))


@dataclass
class SlaveFollowing:
    """The teleoperation slave (experiment 3's OctArm against its plane) following a planned
    path: ``path`` (section space), the section-coordinate ``trajectory`` commanded, and what
    the slave did: ``times`` [s], commanded and measured section coordinates (T x 9), the largest
    contact force on the plane [N] and the largest command-tracking error."""

    path: object
    trajectory: object
    times: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    max_contact_force: float
    tracking_error: float


def planning_contact_scene(obstacles: list[Obstacle], law: "SurfaceParams") -> ContactScene:
    """The planner's ``obstacles`` as a frictionless ``ContactScene`` with ``law``'s contact
    stiffness and damping (``contact.surface_contact_params``): what the executed motion
    touches."""
    configs = [
        ObstacleConfig(
            f"obstacle{k}", o.shape, list(o.size), position=list(o.position), friction=0.0
        )
        for k, o in enumerate(obstacles)
    ]
    return ContactScene(configs, surface_contact_params(law))


def slave_follows_plan(
    start: ArrayLike,
    goal: ArrayLike,
    ball_radius: float = 0.05,
    velocity_limit: float = 0.3,
    acceleration_limit: float = 0.6,
    settle: float = 2.0,
    seed: int = 0,
) -> SlaveFollowing:
    """Plan, in section space, the experiment-3 slave's motion from ``start`` to ``goal``
    (section coordinates, 9) around the solid behind its plane and a ball placed on the direct
    path's midway tip, with the links as capsules (``CollisionScene(collision="capsule")``);
    then command the time-parameterised path to ``AddOctArmSlave``'s controller (the muscles
    and ``PccPlant`` of the teleoperation loop) through a ``TrajectorySource``, the slave
    touching those same obstacles through the same capsules (``contact.BodyContact``, the
    plane's contact law: ``planning_contact_scene``), and record the contact force. Returns
    ``SlaveFollowing``."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource

    from continuum_drake.experiments.teleoperation import experiment_config
    from continuum_drake.simulation import run_diagram
    from continuum_drake.teleop import AddOctArmSlave, slave_model

    base = experiment_config("unknown_obstacle")
    model = slave_model(base)
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    middle = model.tip_position(section_to_joint(model, (start + goal) / 2))
    obstacles = [
        # 1 mm beyond the thickest capsule: the straight robot's base cap would touch at 0.
        surface_obstacle(base.surface, offset=float(model.segment_radius.max()) + 1e-3),
        Obstacle("sphere", [ball_radius], middle.tolist()),
    ]
    scene = CollisionScene(model, obstacles, collision="capsule")
    config = replace(
        base, surface=None, body_contact=planning_contact_scene(obstacles, base.surface)
    )
    path = plan_path(
        scene, start, goal, PlannerConfig(space="section", seed=seed, max_joint_bend=0.6)
    )
    trajectory = time_parameterize(path.waypoints, velocity_limit, acceleration_limit)
    builder = DiagramBuilder()
    slave = AddOctArmSlave(builder, config)
    source = builder.AddNamedSystem("planned_commands", TrajectorySource(trajectory))
    fresh = builder.AddNamedSystem("command_age", ConstantVectorSource([0.0]))
    builder.Connect(source.get_output_port(), slave.slave_controller.GetInputPort("command"))
    builder.Connect(fresh.get_output_port(0), slave.slave_controller.GetInputPort("command_age"))
    logs = {
        name: LogVectorOutput(port, builder, 0.01)
        for name, port in (
            ("commanded", source.get_output_port()),
            ("measured", slave.octarm.GetOutputPort("section_bends")),
            ("contact", slave.surface.GetOutputPort("contact_force")),
        )
    }
    AddRunRecorder(  # inside data.run_recording.recording_runs (a script's --bag)
        builder,
        f"planned_slave_seed{seed}",
        model,
        slave.octarm.GetOutputPort("state"),
        {"planned_command": source.get_output_port()},
    )
    diagram = builder.Build()

    def set_initial(diagram, context):
        slave.octarm.set_configuration(
            slave.octarm.GetMyMutableContextFromRoot(context), section_to_joint(model, start)
        )

    stats = run_diagram(
        diagram, trajectory.end_time() + settle, config.simulator_config, set_initial=set_initial
    )
    context = stats.simulator.get_context()
    data = {name: log.FindLog(context).data().T for name, log in logs.items()}
    times = logs["commanded"].FindLog(context).sample_times()
    return SlaveFollowing(
        path,
        trajectory,
        times,
        data["commanded"],
        data["measured"],
        float(data["contact"].max()),
        float(np.abs(data["commanded"] - data["measured"]).max()),
    )
