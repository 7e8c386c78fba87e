"""Collision-free motion planning for PCC robots (2.3.3, Fig. 2.14): OMPL's sampling-based
planners on Drake's collision checking, and the executed motion.

``CollisionScene`` holds the robot (``to_sdf``) and its obstacles in a ``RobotDiagram`` with a
``SceneGraphCollisionChecker``; ``plan_path`` searches with OMPL (RRT, RRTConnect or RRT*, as
MoveIt does) in joint space (the ``PccModel``'s q) or in section space (U, V and, when
extensible, s per section: the constant-curvature constraint built in), shortcuts the path and
returns it; ``time_parameterize`` turns waypoints into a ``PiecewisePolynomial`` that stops at
each waypoint within velocity and acceleration limits (so it follows the checked straight edges
exactly); ``execute_path`` plays it through a ``TrajectorySource`` into a computed-torque
controller on ``PccPlant`` and checks the executed motion against the obstacles.
"""

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Optional, Union

import numpy as np
from pydrake.geometry import Box, Cylinder, Shape, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial, Trajectory

from continuum_drake.data.run_recording import AddRunRecorder
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.pcc.multibody_chain import chain_links, multibody_projection, to_sdf
from continuum_drake.simulation import run_diagram
from continuum_drake.validation import (
    require,
    require_choice,
    require_fields,
    require_instance,
    require_int,
    require_nonnegative,
    require_positive,
    require_vector,
)

if TYPE_CHECKING:
    from continuum_drake.params import TendrilParams

PLANNERS = ("RRT", "RRTConnect", "RRTstar")
"""OMPL planners ``PlannerConfig.planner`` selects (MoveIt's default is RRTConnect)."""

SPACES = ("joint", "section")
"""Planning spaces: the model's joint coordinates q, or (U, V[, s]) per section."""

SHAPES = {"box": 3, "sphere": 1, "cylinder": 2}
"""Obstacle shapes and the number of ``size`` entries each takes."""


@dataclass
class Obstacle:
    """A fixed obstacle in the robot's base frame."""

    shape: str = "box"
    """"box" (size: x, y, z edge lengths), "sphere" (radius) or "cylinder" (radius, length;
    axis z)."""
    size: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.1])
    """Dimensions [m], all > 0 (see ``shape``)."""
    position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Centre [m]."""

    def __post_init__(self):
        require_fields(self)
        require_choice("shape", self.shape, tuple(SHAPES))
        require_vector("size", self.size, SHAPES[self.shape], lambda x: x > 0, "dimensions > 0 [m]")
        require_vector("position", self.position, 3)

    def geometry(self) -> Shape:
        """The Drake shape."""
        if self.shape == "box":
            return Box(*self.size)
        if self.shape == "sphere":
            return Sphere(self.size[0])
        return Cylinder(*self.size)


@dataclass
class PlannerConfig:
    """How ``plan_path`` searches."""

    planner: str = "RRTConnect"
    """One of ``PLANNERS``."""
    space: str = "joint"
    """One of ``SPACES``."""
    time_limit: float = 5.0
    """Longest search [s], at most an hour."""
    seed: int = 0
    """Seed of OMPL's random numbers: the same seed, scene and query give the same path."""
    max_joint_bend: float = 0.5
    """Bound on every joint's u and v [rad] (section space: n times it per section)."""
    edge_step: float = 0.02
    """Largest step between the states checked along an edge [rad, or m for s], in [1e-5, 1]
    (a smaller one would check an edge's states for ever)."""
    shortcut_iterations: int = 100
    """Random shortcut attempts on the found path (0: none; at most a million)."""

    def __post_init__(self):
        require_fields(self)
        require_choice("planner", self.planner, PLANNERS)
        require_choice("space", self.space, SPACES)
        require("time_limit", self.time_limit, lambda t: 0 < t <= 3600.0, "in (0, 3600] [s]")
        require_int("seed", self.seed, 0, 2**31 - 1)
        require(
            "max_joint_bend", self.max_joint_bend, lambda b: 0 < b <= math.pi, "in (0, pi] [rad]"
        )
        require("edge_step", self.edge_step, lambda h: 1e-5 <= h <= 1.0, "in [1e-5, 1] [rad or m]")
        require_int("shortcut_iterations", self.shortcut_iterations, 0, 10**6)


@dataclass(frozen=True)
class PlanningRobot:
    """What planning needs of a robot: its SDF, the bodies of its segments base to tip, the map
    q -> checker-plant positions (P q + p0), and per section the (u, v) coordinate indices of
    its joints and the index and range of its arc length (extensible sections) or None.
    ``PlanningRobot.of`` makes one of a ``PccModel`` or of the Tendril's ``TendrilParams``."""

    name: str
    sdf: str
    bodies: tuple
    P: np.ndarray
    p0: np.ndarray
    section_joints: tuple
    arc_lengths: tuple
    universal_joints: tuple = ()
    """Names of the SDF's universal joints in q order (2 coordinates each), when q maps onto the
    plant by joint rather than by ``P``: ``CollisionScene`` then builds P from the plant."""
    stiffness: tuple = ()
    """Joint spring stiffness per q coordinate [N m/rad] (robots executed on a MultibodyPlant)."""
    excluded_pairs: tuple = ()
    """Pairs (i, j) of ``bodies`` never checked against each other besides consecutive ones
    (capsules whose rounded ends overlap at every bend: ``BodyContact.excluded_pairs``)."""

    @property
    def nq(self) -> int:
        """Number of model coordinates q."""
        return self.P.shape[1]

    @property
    def num_sections(self) -> int:
        """Number of sections."""
        return len(self.section_joints)

    @staticmethod
    def of(
        robot: Union[PccModel, "TendrilParams", "PlanningRobot"], collision: str = "cylinder"
    ) -> "PlanningRobot":
        """The description of a ``PccModel`` (q: its coordinates) or of ``TendrilParams`` (q:
        the Tendril's [u_0, v_0, u_1, ...] joint angles, as ``tendril.joint_positions``). A
        ``PccModel``'s links carry ``collision`` geometry: "cylinder", or "capsule" (the
        geometry ``contact.BodyContact`` touches with, its filtered pairs filtered too)."""
        from continuum_drake.params import TendrilParams

        require_choice("collision", collision, ("cylinder", "capsule"))
        if collision == "capsule" and not isinstance(robot, PccModel):
            raise ValueError("collision 'capsule' is for a PccModel's links")

        if isinstance(robot, PlanningRobot):
            return robot
        if isinstance(robot, PccModel):
            n = robot.segments_per_section
            joints = tuple(
                tuple(
                    (int(robot.u_index[j]), int(robot.v_index[j]))
                    for j in range(i * n, (i + 1) * n)
                )
                for i in range(robot.num_sections)
            )
            arcs = tuple(
                (int(robot.s_index[i]), s.s_min, s.s_max) if robot.extensible else None
                for i, s in enumerate(robot.sections)
            )
            P, p0 = multibody_projection(robot)
            # Bodies with geometry, base to tip: consecutive ones share a joint or are welded.
            links = [link for link in chain_links(robot) if link["cylinder"] is not None]
            excluded = ()
            if collision == "capsule":
                from continuum_drake.contact.body_contact import BodyContact

                cylinders = [link["cylinder"] for link in links]
                excluded = tuple(BodyContact.excluded_pairs(cylinders, self_contact=True))
            return PlanningRobot(
                "pcc_robot",
                to_sdf(robot, collision=collision),
                tuple(link["name"] for link in links),
                P,
                p0,
                joints,
                arcs,
                excluded_pairs=excluded,
            )
        if isinstance(robot, TendrilParams):
            from continuum_drake.tendril import tendril_sdf

            counts = robot.segments_per_section
            starts = np.concatenate([[0], np.cumsum(counts)])
            joints = tuple(
                tuple((2 * k, 2 * k + 1) for k in range(starts[i], starts[i + 1]))
                for i in range(len(counts))
            )
            nq = 2 * int(starts[-1])
            return PlanningRobot(
                "tendril",
                tendril_sdf(robot),
                tuple(f"element{k}" for k in range(starts[-1])),
                np.eye(nq),
                np.zeros(nq),
                joints,
                (None,) * len(counts),
                tuple(f"uj{k}" for k in range(starts[-1])),
                tuple(
                    float(k) for k, n in zip(robot.joint_stiffness, counts) for _ in range(2 * n)
                ),
            )
        raise ValueError(f"robot must be a PccModel or TendrilParams, got {type(robot).__name__}")


class PlanningError(ValueError):
    """No path: a start or goal in collision or out of bounds, or no solution in the time limit."""


class CollisionScene:
    """A robot (a ``PccModel``, or ``TendrilParams`` for the Tendril) and its ``obstacles`` in one
    ``RobotDiagram`` (Drake's planning world), checked by a ``SceneGraphCollisionChecker``.

    Collision geometry is the SDF's cylinders (``collision="capsule"``: capsules, as
    ``contact.BodyContact``'s, with its filtered pairs); consecutive bodies (which share a
    joint, or at the midpoint placement a weld) are not checked against each other, every other
    pair is (self-collision), and
    every segment against every obstacle, with ``padding`` [m] added to the robot-environment
    distances. Configurations are the robot's q (``PlanningRobot.of``). ``model`` is the
    ``PccModel`` (None for the Tendril), ``robot`` the ``PlanningRobot``.
    """

    def __init__(
        self,
        model: Union[PccModel, "TendrilParams", PlanningRobot],
        obstacles: Sequence[Obstacle] = (),
        padding: float = 0.0,
        edge_step: float = 0.02,
        collision: str = "cylinder",
    ) -> None:
        robot = PlanningRobot.of(model, collision)
        obstacles = list(obstacles)
        for i, obstacle in enumerate(obstacles):
            require_instance(f"obstacles[{i}]", obstacle, Obstacle)
        require_nonnegative("padding", padding)
        require_positive("edge_step", edge_step)
        self.model = model if isinstance(model, PccModel) else None
        self.robot, self.obstacles, self.padding = robot, obstacles, float(padding)
        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        instance = Parser(plant).AddModelsFromString(robot.sdf, "sdf")[0]
        for i, obstacle in enumerate(obstacles):
            pose = RigidTransform(np.asarray(obstacle.position, dtype=float))
            plant.RegisterCollisionGeometry(
                plant.world_body(),
                pose,
                obstacle.geometry(),
                f"obstacle{i}",
                CoulombFriction(1.0, 1.0),
            )
            plant.RegisterVisualGeometry(
                plant.world_body(),
                pose,
                obstacle.geometry(),
                f"obstacle{i}",
                np.array([0.8, 0.3, 0.2, 0.6]),
            )
        plant.Finalize()
        self.diagram = builder.Build()
        self.checker = SceneGraphCollisionChecker(
            model=self.diagram,
            robot_model_instances=[instance],
            edge_step_size=edge_step,
            env_collision_padding=self.padding,
            self_collision_padding=0.0,
        )
        self.plant = self.checker.plant()
        bodies = [self.plant.GetBodyByName(name, instance) for name in robot.bodies]
        for a, b in zip(bodies[:-1], bodies[1:]):  # consecutive bodies share a joint (or a weld)
            self.checker.SetCollisionFilteredBetween(a, b, True)
        for i, j in robot.excluded_pairs:
            self.checker.SetCollisionFilteredBetween(bodies[i], bodies[j], True)
        self._P, self._p0 = robot.P, robot.p0
        if robot.universal_joints:  # q -> plant positions by joint (the plant orders them itself)
            self._P = np.zeros((self.plant.num_positions(), robot.nq))
            for k, name in enumerate(robot.universal_joints):
                start = self.plant.GetJointByName(name, instance).position_start()
                self._P[start, 2 * k] = self._P[start + 1, 2 * k + 1] = 1.0
        self.checks = 0
        """Configurations checked so far."""

    def plant_positions(self, q: Sequence[float]) -> np.ndarray:
        """The checker plant's positions of model coordinates ``q``."""
        return self._P @ np.asarray(q, dtype=float) + self._p0

    def is_free(self, q: Sequence[float]) -> bool:
        """True if configuration ``q`` (nq) touches neither an obstacle nor itself."""
        self.checks += 1
        return bool(self.checker.CheckConfigCollisionFree(self.plant_positions(q)))

    def edge_is_free(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        """True if the straight joint-space edge from ``q0`` to ``q1`` is free (checked every
        ``edge_step``)."""
        steps = max(
            1,
            int(
                math.ceil(
                    np.abs(np.asarray(q1) - np.asarray(q0)).max() / self.checker.edge_step_size()
                )
            ),
        )
        return all(self.is_free(q0 + (q1 - q0) * k / steps) for k in range(steps + 1))

    def clearance(self, q: Sequence[float]) -> float:
        """Smallest distance [m] between the robot and an obstacle at ``q`` (negative:
        penetration); +inf without obstacles."""
        if not self.obstacles:
            return math.inf
        clearance = self.checker.CalcRobotClearance(
            self.plant_positions(q), influence_distance=10.0
        )
        robot_environment = [
            d
            for d, kind in zip(clearance.distances(), clearance.collision_types())
            if int(kind) == 1
        ]  # RobotCollisionType.kEnvironmentCollision
        return float(min(robot_environment)) if robot_environment else math.inf


def section_to_joint(
    robot: Union[PccModel, "TendrilParams", PlanningRobot], coordinates: np.ndarray
) -> np.ndarray:
    """Joint coordinates q (nq) of section coordinates (N x (2 or 3): U, V [rad][, s [m]]) of a
    ``PccModel``, ``TendrilParams`` or ``PlanningRobot``: each of section i's n_i joints bends
    U_i / n_i, V_i / n_i (constant curvature); s goes to the section's arc-length coordinate."""
    robot = PlanningRobot.of(robot)
    width = 3 if any(a is not None for a in robot.arc_lengths) else 2
    x = np.asarray(coordinates, dtype=float).reshape(robot.num_sections, width)
    q = np.zeros(robot.nq)
    for i, joints in enumerate(robot.section_joints):
        for u, v in joints:
            q[u], q[v] = x[i, 0] / len(joints), x[i, 1] / len(joints)
        if robot.arc_lengths[i] is not None:
            q[robot.arc_lengths[i][0]] = x[i, 2]
    return q


def planning_bounds(
    robot: Union[PccModel, "TendrilParams", PlanningRobot], config: PlannerConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of ``config.space`` for a ``PccModel``, ``TendrilParams`` or
    ``PlanningRobot``: +-``max_joint_bend`` per joint (n_i times it per section in section
    space) and [s_min, s_max] per extensible section."""
    robot = PlanningRobot.of(robot)
    bend = config.max_joint_bend
    if config.space == "joint":
        low, high = np.full(robot.nq, -bend), np.full(robot.nq, bend)
        for arc in robot.arc_lengths:
            if arc is not None:
                low[arc[0]], high[arc[0]] = arc[1], arc[2]
        return low, high
    rows = []
    for joints, arc in zip(robot.section_joints, robot.arc_lengths):
        rows += [(-len(joints) * bend, len(joints) * bend)] * 2 + (
            [(arc[1], arc[2])] if arc is not None else []
        )
    rows = np.array(rows)
    return rows[:, 0], rows[:, 1]


@dataclass
class PlannedPath:
    """What ``plan_path`` found: ``waypoints`` in the planning space (k x dim) and as model q
    (``joint_waypoints``, k x nq), before shortcutting too (``raw_waypoints``); planning and
    shortcut times [s]; joint-space length; collision checks used."""

    planner: str
    space: str
    waypoints: np.ndarray
    joint_waypoints: np.ndarray
    raw_waypoints: np.ndarray
    planning_time: float
    shortcut_time: float
    checks: int

    @property
    def length(self) -> float:
        """Joint-space length of the path (sum of edge norms)."""
        return float(np.linalg.norm(np.diff(self.joint_waypoints, axis=0), axis=1).sum())


def _to_joint(robot, space):
    return (
        (lambda x: np.asarray(x, dtype=float))
        if space == "joint"
        else (lambda x: section_to_joint(robot, x))
    )


def shortcut(
    waypoints: np.ndarray,
    edge_is_free: Callable[[np.ndarray, np.ndarray], bool],
    iterations: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Random shortcutting: pick two points on the path, keep the straight edge between them
    if ``edge_is_free`` (their own points): ``iterations`` attempts with numpy Generator ``rng``.
    Returns the new waypoints (k' x dim)."""
    path = [np.asarray(w, dtype=float) for w in waypoints]
    for _ in range(iterations):
        if len(path) < 3:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False))
        if j - i < 2:
            continue
        if edge_is_free(path[i], path[j]):
            path = path[: i + 1] + path[j:]
    return np.array(path)


def plan_path(
    scene: CollisionScene,
    start: Sequence[float],
    goal: Sequence[float],
    config: Optional[PlannerConfig] = None,
) -> PlannedPath:
    """A collision-free path from ``start`` to ``goal`` (points of ``config.space``: model q,
    or section coordinates N x (2 or 3) flattened) in ``scene``. Raises ``PlanningError`` naming
    the start or goal when it is in collision or out of bounds, or when the planner finds no
    path in ``config.time_limit``. Returns ``PlannedPath``."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    config = PlannerConfig() if config is None else config
    require_instance("scene", scene, CollisionScene)
    require_instance("config", config, PlannerConfig)
    low, high = planning_bounds(scene.robot, config)
    dim = low.size
    to_joint = _to_joint(scene.robot, config.space)
    points = {}
    for name, point in (("start", start), ("goal", goal)):
        point = np.asarray(require_vector(name, point, dim), dtype=float)
        if np.any(point < low - 1e-12) or np.any(point > high + 1e-12):
            raise PlanningError(
                f"{name} is outside the planning bounds {low.round(3).tolist()} .. "
                f"{high.round(3).tolist()}: {point.round(4).tolist()}"
            )
        if not scene.is_free(to_joint(point)):
            raise PlanningError(f"{name} is in collision: {point.round(4).tolist()}")
        points[name] = point
    level = ou.getLogLevel()
    ou.setLogLevel(
        ou.LogLevel.LOG_NONE
    )  # OMPL warns that a reseed affects only new generators (ours are)
    ou.RNG.setSeed(config.seed + 1)
    ou.setLogLevel(ou.LogLevel.LOG_WARN)  # no per-query progress lines
    try:
        return _search(scene, points, low, high, to_joint, config, og, ob)
    finally:
        ou.setLogLevel(level)


def _search(scene, points, low, high, to_joint, config, og, ob):
    dim = low.size
    checks_before = scene.checks
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for k in range(dim):
        bounds.setLow(k, float(low[k]))
        bounds.setHigh(k, float(high[k]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(
        lambda state: scene.is_free(to_joint([state[k] for k in range(dim)]))
    )
    information = setup.getSpaceInformation()
    information.setStateValidityCheckingResolution(
        min(1.0, config.edge_step / space.getMaximumExtent())
    )
    ompl_start, ompl_goal = space.allocState(), space.allocState()
    for k in range(dim):
        ompl_start[k], ompl_goal[k] = float(points["start"][k]), float(points["goal"][k])
    setup.setStartAndGoalStates(ompl_start, ompl_goal)
    planner = getattr(og, config.planner)(information)
    setup.setPlanner(planner)
    if config.planner == "RRTstar":  # stop at the first solution: repeatable, like RRT
        objective = ob.PathLengthOptimizationObjective(information)
        objective.setCostThreshold(ob.Cost(math.inf))
        setup.setOptimizationObjective(objective)
    began = time.perf_counter()
    status = setup.solve(config.time_limit)
    planning_time = time.perf_counter() - began
    if not setup.haveExactSolutionPath():
        raise PlanningError(f"{config.planner} found no path in {config.time_limit:g} s ({status})")
    path = setup.getSolutionPath()
    raw = np.array([[path.getState(i)[k] for k in range(dim)] for i in range(path.getStateCount())])
    began = time.perf_counter()
    waypoints = shortcut(
        raw,
        lambda a, b: scene.edge_is_free(to_joint(a), to_joint(b)),
        config.shortcut_iterations,
        np.random.default_rng(config.seed),
    )
    shortcut_time = time.perf_counter() - began
    joint = np.array([to_joint(w) for w in waypoints])
    return PlannedPath(
        config.planner,
        config.space,
        waypoints,
        joint,
        raw,
        planning_time,
        shortcut_time,
        scene.checks - checks_before,
    )


def time_parameterize(
    joint_waypoints: np.ndarray, velocity_limit: float = 0.5, acceleration_limit: float = 1.0
) -> PiecewisePolynomial:
    """A ``PiecewisePolynomial`` through ``joint_waypoints`` (k x nq) that rests at each one and
    moves along the straight edges between them: per edge the cubic q0 + (q1 - q0)(3 tau^2 - 2
    tau^3), its duration the shortest with every coordinate's speed <= ``velocity_limit`` [rad/s
    or m/s] (peak 1.5 |dq| / T) and acceleration <= ``acceleration_limit`` (peak 6 |dq| / T^2)."""
    for name, limit in (
        ("velocity_limit", velocity_limit),
        ("acceleration_limit", acceleration_limit),
    ):
        # A limit so small that the trajectory would last longer than a day is refused.
        require(name, limit, lambda x: 1e-4 <= x <= 1e6, "in [1e-4, 1e6] [rad/s or m/s, per s]")
    q = np.asarray(joint_waypoints, dtype=float)
    if q.ndim != 2 or len(q) < 2 or not np.all(np.isfinite(q)):
        raise ValueError(f"joint_waypoints must be at least 2 finite rows, got shape {q.shape}")
    times = [0.0]
    for a, b in zip(q[:-1], q[1:]):
        step = np.abs(b - a).max()
        times.append(
            times[-1]
            + max(1.5 * step / velocity_limit, math.sqrt(6 * step / acceleration_limit), 1e-3)
        )
    return PiecewisePolynomial.CubicHermite(np.array(times), q.T, np.zeros_like(q.T))


class ComputedTorqueController(LeafSystem):
    """Tracks a joint trajectory on ``PccPlant``: every ``period`` s, tau = ID(q, qd, qdd_d +
    kp (q_d - q) + kd (qd_d - qd)) with the model's Newton-Euler inverse dynamics (springs,
    dampers and gravity included), held between updates.

    .. pydrake_system::

        name: ComputedTorqueController
        input_ports:
        - state
        - desired
        output_ports:
        - tau

    ``state`` (2 nq): the plant's [q, qd]; ``desired`` (3 nq): [q_d, qd_d, qdd_d] (a
    ``TrajectorySource`` with two derivatives); ``tau`` (nq) generalized forces.
    """

    def __init__(self, model, period=0.002, kp=400.0, kd=40.0):
        LeafSystem.__init__(self)
        require_instance("model", model, PccModel)
        require_positive("period", period)
        require_positive("kp", kp)
        require_positive("kd", kd)
        self.model, self.kp, self.kd = model, float(kp), float(kd)
        n = model.nq
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self._desired = self.DeclareVectorInputPort("desired", 3 * n)
        self.tau_state = self.DeclareDiscreteState(BasicVector(np.zeros(n)))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("tau", self.tau_state)

    def _update(self, context, discrete_state):
        n = self.model.nq
        x, d = self._state.Eval(context), self._desired.Eval(context)
        q, qd = x[:n], x[n:]
        qdd = d[2 * n :] + self.kp * (d[:n] - q) + self.kd * (d[n : 2 * n] - qd)
        discrete_state.get_mutable_vector(self.tau_state).SetFromVector(
            self.model.inverse_dynamics(q, qd, qdd)
        )


@dataclass
class Execution:
    """An executed trajectory: ``times`` [s], ``q`` and ``q_desired`` (T x nq) sampled every
    ``log_period``; the largest tracking error [rad or m], the smallest clearance to the
    obstacles [m] and whether every sample was collision free."""

    times: np.ndarray
    q: np.ndarray
    q_desired: np.ndarray
    tracking_error: float
    min_clearance: float
    collision_free: bool


def execute_path(
    scene: CollisionScene,
    trajectory: Trajectory,
    settle: float = 0.5,
    time_step: float = 0.002,
    log_period: float = 0.01,
) -> Execution:
    """Play ``trajectory`` (q over time) on the scene's robot through a ``TrajectorySource``
    and a computed-torque controller, starting at rest at its first point, for its duration
    plus ``settle`` [s]; check every logged sample against the scene. A ``PccModel`` runs on a
    discrete ``PccPlant`` (``time_step``) with ``ComputedTorqueController``; the Tendril on a
    continuous ``MultibodyPlant`` of its SDF with joint springs, driven by Drake's
    ``PidController`` and ``InverseDynamics`` plus spring feedforward. Returns ``Execution``."""
    require_instance("scene", scene, CollisionScene)
    require_nonnegative("settle", settle)
    model = scene.model
    if model is None:
        return _execute_on_multibody(scene, trajectory, settle, log_period)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("robot", PccPlant(model, time_step=time_step))
    source = builder.AddNamedSystem(
        "trajectory",
        TrajectorySource(
            trajectory, output_derivative_order=2, zero_derivatives_beyond_limits=True
        ),
    )
    controller = builder.AddNamedSystem(
        "controller", ComputedTorqueController(model, period=time_step)
    )
    builder.Connect(plant.GetOutputPort("state"), controller.GetInputPort("state"))
    builder.Connect(source.get_output_port(), controller.GetInputPort("desired"))
    builder.Connect(controller.GetOutputPort("tau"), plant.GetInputPort("tau"))
    state_log = LogVectorOutput(plant.GetOutputPort("state"), builder, log_period)
    desired_log = LogVectorOutput(source.get_output_port(), builder, log_period)
    AddRunRecorder(  # inside data.run_recording.recording_runs (a script's --bag)
        builder,
        "computed_torque_execution",
        model,
        plant.GetOutputPort("state"),
        {"tau": controller.GetOutputPort("tau")},
    )
    diagram = builder.Build()
    q0 = trajectory.value(trajectory.start_time()).ravel()

    def set_initial(diagram, context):
        plant.set_configuration(plant.GetMyMutableContextFromRoot(context), q0)

    duration = trajectory.end_time() - trajectory.start_time() + settle
    stats = run_diagram(diagram, duration, set_initial=set_initial)
    context = stats.simulator.get_context()
    n = model.nq
    return _checked(
        scene,
        state_log.FindLog(context).sample_times(),
        state_log.FindLog(context).data().T[:, :n],
        desired_log.FindLog(context).data().T[:, :n],
    )


def _checked(scene, times, q, q_desired):
    """``Execution`` of executed ``q`` and planned ``q_desired`` (T x nq), checked against
    ``scene``."""
    clearance = min((scene.clearance(x) for x in q), default=math.inf)
    free = all(scene.is_free(x) for x in q)
    return Execution(times, q, q_desired, float(np.abs(q - q_desired).max()), clearance, free)


def _execute_on_multibody(scene, trajectory, settle, log_period, kp=400.0, kd=40.0):
    """``execute_path`` for robots without a ``PccModel`` (the Tendril): see there."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
    from pydrake.systems.controllers import InverseDynamics, PidController
    from pydrake.systems.primitives import Adder, Gain, MatrixGain

    from continuum_drake.pcc.multibody_chain import JointSprings

    robot = scene.robot
    P = scene._P  # q -> plant positions (a permutation here)
    stiffness_plant = P @ np.asarray(robot.stiffness, dtype=float)
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModelsFromString(robot.sdf, "sdf")
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    control_plant = MultibodyPlant(0.0)
    Parser(control_plant).AddModelsFromString(robot.sdf, "sdf")
    control_plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    control_plant.Finalize()
    n = robot.nq
    # Applied force = the joint springs -K q + their feedforward K q_d (from the plan) + M(q) a +
    # C(q, v), with the commanded acceleration a = qdd_d + kp (q_d - q) + kd (qd_d - qd) (Drake's
    # PidController and InverseDynamics on a copy of the plant without springs).
    springs = builder.AddNamedSystem("joint_springs", JointSprings(stiffness_plant))
    planned_springs = builder.AddNamedSystem("planned_springs", JointSprings(stiffness_plant))
    cancel = builder.AddNamedSystem("spring_feedforward", Gain(-1.0, n))
    feedback = builder.AddNamedSystem(
        "pd", PidController(np.full(n, kp), np.zeros(n), np.full(n, kd))
    )
    commanded = builder.AddNamedSystem("commanded_acceleration", Adder(2, n))
    dynamics = builder.AddNamedSystem("inverse_dynamics", InverseDynamics(control_plant))
    total = builder.AddNamedSystem("applied", Adder(3, n))
    states = builder.AddNamedSystem(
        "trajectory",
        TrajectorySource(
            trajectory, output_derivative_order=1, zero_derivatives_beyond_limits=True
        ),
    )
    accelerations = builder.AddNamedSystem(
        "accelerations", TrajectorySource(trajectory.derivative(2))
    )
    to_plant = np.block([[P, np.zeros_like(P)], [np.zeros_like(P), P]])
    desired = builder.AddNamedSystem("desired_state", MatrixGain(to_plant))
    desired_acceleration = builder.AddNamedSystem("desired_acceleration", MatrixGain(P))
    builder.Connect(plant.get_state_output_port(), springs.get_input_port(0))
    builder.Connect(states.get_output_port(), desired.get_input_port())
    builder.Connect(desired.get_output_port(), planned_springs.get_input_port(0))
    builder.Connect(planned_springs.get_output_port(0), cancel.get_input_port())
    builder.Connect(plant.get_state_output_port(), feedback.get_input_port_estimated_state())
    builder.Connect(desired.get_output_port(), feedback.get_input_port_desired_state())
    builder.Connect(accelerations.get_output_port(), desired_acceleration.get_input_port())
    builder.Connect(desired_acceleration.get_output_port(), commanded.get_input_port(0))
    builder.Connect(feedback.get_output_port_control(), commanded.get_input_port(1))
    builder.Connect(plant.get_state_output_port(), dynamics.get_input_port_estimated_state())
    builder.Connect(commanded.get_output_port(), dynamics.get_input_port_desired_acceleration())
    builder.Connect(springs.get_output_port(0), total.get_input_port(0))
    builder.Connect(cancel.get_output_port(), total.get_input_port(1))
    builder.Connect(dynamics.get_output_port_generalized_force(), total.get_input_port(2))
    builder.Connect(total.get_output_port(), plant.get_applied_generalized_force_input_port())
    state_log = LogVectorOutput(plant.get_state_output_port(), builder, log_period)
    desired_log = LogVectorOutput(states.get_output_port(), builder, log_period)
    diagram = builder.Build()
    q0 = trajectory.value(trajectory.start_time()).ravel()

    def set_initial(diagram, context):
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), P @ q0)

    stats = run_diagram(
        diagram, trajectory.end_time() - trajectory.start_time() + settle, set_initial=set_initial
    )
    context = stats.simulator.get_context()
    q = (
        state_log.FindLog(context).data().T[:, : plant.num_positions()] @ P
    )  # plant order -> q order
    return _checked(
        scene,
        state_log.FindLog(context).sample_times(),
        q,
        desired_log.FindLog(context).data().T[:, :n],
    )
