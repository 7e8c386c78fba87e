"""KMF on the tendon-driven Tendril (4.3.3, Fig. 4.14): inspection points that the tip must reach
with its endoscope centred on a target. ``TendrilInspectionConfig`` and
``MakeTendrilInspectionDiagram`` (docs/tendons.md).

The task KMF controls has five coordinates, all in metres: the tip's position (3, from an
external tracker) and where the current target sits in the endoscope's view (2: its bearings
atan2(x_c, z_c), atan2(y_c, z_c), times ``view_length``). A goal is the viewpoint with the
target centred, [viewpoint; 0; 0]. The primitives (2N: U, V rates per section [rad/s]) act on
the tendons' motor positions through the routing's kinematics at the straight robot
(``TendonPrimitiveIntegrator``): the motors take up and let out their tendons as those bends
ask. The Tendril is a space robot: no gravity.
"""

import sys
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector_, Diagram, DiagramBuilder, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, values
from continuum_drake.errors import system_error
from continuum_drake.kmf.controller import KmfController, KmfParams
from continuum_drake.pcc.model import PccModel
from continuum_drake.tendons import AddTendril, TendonGeometry, TendrilConfig
from continuum_drake.tendril import EndoscopeCamera
from continuum_drake.validation import (
    require_fields,
    require_instance,
    require_int,
    require_nonnegative,
    require_positive,
    require_time,
    require_vector,
)

ENDOSCOPE = EndoscopeCamera()
"""The Tendril's endoscope (``tendril.EndoscopeCamera``, 160 x 120 px, 60 degrees vertical): its
field of view sets how centred a view is."""

TASK_SIZE = 5
"""Tip position (3) and the target's place in the view (2)."""


@dataclass
class InspectionPoint:
    """Where the tip must be, and what its endoscope must centre."""

    viewpoint: list[float] = field(default_factory=lambda: [0.3, -0.3, 0.9])
    """The tip's goal in the base frame [m]."""
    target: list[float] = field(default_factory=lambda: [0.5, -0.5, 1.0])
    """The point to centre in the view, in the base frame [m]."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_vector("viewpoint", self.viewpoint, 3, accepted="(x, y, z) finite numbers [m]")
        require_vector("target", self.target, 3, accepted="(x, y, z) finite numbers [m]")
        if np.linalg.norm(np.subtract(self.target, self.viewpoint)) < 0.02:
            raise ValueError("target must lie at least 2 cm from the viewpoint")


def _tendril_kmf_params() -> KmfParams:
    return KmfParams(
        primitive_duration=2.0,
        step=0.04,
        reach_radius=0.006,
        explore_primitives=14,
        explore_magnitude=0.04,
        max_primitive=0.15,
        mispredict_threshold=0.02,
        settle_time=1.0,
        next_goal_pause=1.0,
    )


@dataclass
class TendrilInspectionConfig:
    """One KMF inspection run of the Tendril."""

    tendril: TendrilConfig = field(default_factory=lambda: TendrilConfig(control="displacement"))
    """The robot, its tendons (displacement control: KMF moves the motors) and the plant's step."""
    points: list[InspectionPoint] = field(default_factory=list)
    """The inspection points, in order (``inspection_points`` draws reachable ones)."""
    params: KmfParams = field(default_factory=_tendril_kmf_params)
    """KMF's settings, in the task's metres and the primitives' rad/s (2 s primitives: the
    lightly damped arm needs them to settle before a displacement is measured)."""
    view_length: float = 0.15
    """Metres of task per unit of normalised image offset: how much the view weighs beside the
    tip's position."""
    tracker_noise: float = 0.0
    """Standard deviation of the tracked tip position [m]."""
    duration: float = 2000.0
    """Longest run [s]; it ends when every point is reached."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_instance("tendril", self.tendril, TendrilConfig)
        require_instance("params", self.params, KmfParams)
        for k, point in enumerate(self.points):
            require_instance(f"points[{k}]", point, InspectionPoint)
        require_positive("view_length", self.view_length)
        require_nonnegative("tracker_noise", self.tracker_noise)
        require_time("duration", self.duration)
        if self.tendril.control != "displacement":
            raise ValueError("tendril.control must be 'displacement': KMF moves the motors")

    def goals(self) -> np.ndarray:
        """(G, 5) KMF goals: each viewpoint with its target centred."""
        return np.array([list(p.viewpoint) + [0.0, 0.0] for p in self.points])

    def centred_offset(self) -> float:
        """The bearing [rad] at which a target's image is 5% of the image width off centre in
        the Tendril's endoscope (``ENDOSCOPE``)."""
        c = ENDOSCOPE
        focal = (c.height / 2) / np.tan(c.fov_y / 2)  # [px]
        return float(np.arctan(0.05 * c.width / focal))


def tip_pose(model: PccModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, p): the tip frame's rotation and position in the base frame (z along the backbone:
    the endoscope's optical axis)."""
    X = model.segment_transforms(q)[-1]
    return X[:3, :3], X[:3, 3]


def inspection_points(
    model: PccModel, count: int = 5, seed: int = 0, distance: float = 0.3, bend: float = 0.9
) -> list[InspectionPoint]:
    """``count`` reachable inspection points: each the tip of a configuration of section bends
    drawn uniformly in +-``bend`` [rad] (spread evenly), its target ``distance`` [m] ahead along
    the endoscope's axis (so a centred view exists)."""
    require_int("count", count, 1)
    require_positive("distance", distance)
    rng = np.random.default_rng(seed)
    points = []
    for _ in range(count):
        q = model.constant_curvature(rng.uniform(-bend, bend, (model.num_sections, 2)))
        R, p = tip_pose(model, q)
        points.append(InspectionPoint(p.tolist(), (p + distance * R[:, 2]).tolist()))
    return points


@TemplateSystem.define(
    "TendonPrimitiveIntegrator_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS
)
def TendonPrimitiveIntegrator_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """KMF's primitive to the tendons' motor positions.

        .. pydrake_system::

            name: TendonPrimitiveIntegrator
            input_ports:
            - primitive
            output_ports:
            - motor_positions

        The primitive (2N: U, V rates per section [rad/s]) is integrated every ``period`` [s]
        into section bends b, each within +-``max_bend`` [rad]; the motors stand at
        x = x_0 + W b [m], W = -J(q_rest) S^+ the tendons' take-up per section bend at the
        straight robot (the routing's kinematics; each tendon follows the bends of every
        section it passes) and x_0 = ``pretension`` / k. A non-finite primitive raises
        ``SimulationError`` naming the port."""

        def _construct(
            self,
            geometry: TendonGeometry,
            period: float = 0.004,
            max_bend: float = 2.5,
            pretension: float = 0.5,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            require_positive("period", period)
            require_positive("max_bend", max_bend)
            require_nonnegative("pretension", pretension)
            self.geometry, self.period = geometry, period
            self.max_bend, self.pretension = max_bend, pretension
            model = geometry.model
            N = model.num_sections
            if model.extensible:
                raise ValueError("TendonPrimitiveIntegrator needs an inextensible model")
            self._W = -geometry.jacobian(model.rest_q) @ np.linalg.pinv(model.bend_map)
            self._x0 = np.full(geometry.num_tendons, pretension / geometry.routing.stiffness)
            self._primitive = self.DeclareVectorInputPort("primitive", 2 * N)
            self.bend_state = self.DeclareDiscreteState(BasicVector_[T](np.zeros(2 * N)))
            """The integrated section bends [rad] (2N)."""
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            self.DeclareVectorOutputPort(
                "motor_positions",
                geometry.num_tendons,
                self._calc,
                prerequisites_of_calc={self.discrete_state_ticket(self.bend_state)},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.geometry,
                other.period,
                other.max_bend,
                other.pretension,
                converter=converter,
            )

        def _update(self, context, discrete_state):
            rate = self._primitive.Eval(context)
            if not all_finite(rate):
                raise system_error(self, "input 'primitive' is not finite", context)
            bends = context.get_discrete_state(self.bend_state).CopyToVector()
            bends = np.clip(bends + self.period * rate, -self.max_bend, self.max_bend)
            discrete_state.get_mutable_vector(self.bend_state).SetFromVector(bends)

        def _calc(self, context, output):
            bends = context.get_discrete_state(self.bend_state).CopyToVector()
            output.SetFromVector(self._x0 + self._W @ bends)

    return Impl


TendonPrimitiveIntegrator = TendonPrimitiveIntegrator_[None]


@TemplateSystem.define("InspectionView_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def InspectionView_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """What KMF reads on the Tendril: the tracked tip and the current target in its view.

        .. pydrake_system::

            name: InspectionView
            input_ports:
            - state
            - goal_index
            output_ports:
            - task

        ``task`` (5) [m]: the tip's position in the base frame (an external tracker's, with
        Gaussian ``noise`` [m]) and ``view_length`` times the current target's bearing from
        the endoscope's axis (``view``; the camera looks along the tip's z). Inside the field of
        view that is where a detector finds the target's image (atan of its normalised image
        coordinates); outside it the same bearing is an idealisation (the target located in the
        module's map). After the last point the last target is kept."""

        def _construct(
            self,
            model: PccModel,
            targets,
            view_length: float = 0.15,
            noise: float = 0.0,
            seed: int = 0,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            self.model = model
            self.targets = np.asarray(targets, dtype=float).reshape(-1, 3)
            if not len(self.targets):
                raise ValueError("targets must hold at least one (x, y, z) point [m]")
            self.view_length, self.noise, self.seed = float(view_length), float(noise), seed
            self._rng = np.random.default_rng(seed)
            self._state = self.DeclareVectorInputPort("state", 2 * model.nq)
            self._goal = self.DeclareVectorInputPort("goal_index", 1)
            self.DeclareVectorOutputPort("task", TASK_SIZE, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.model,
                other.targets,
                other.view_length,
                other.noise,
                other.seed,
                converter=converter,
            )

        def view(self, q: np.ndarray, target: np.ndarray) -> np.ndarray:
            """The bearing of ``target`` [m] from the endoscope's axis at q: (atan2(x_c, z_c),
            atan2(y_c, z_c)) [rad], its normalised image coordinates near the centre."""
            R, p = tip_pose(self.model, q)
            c = R.T @ (target - p)
            return np.arctan2(c[:2], c[2])

        def _calc(self, context, output):
            x = values(self._state.Eval(context))
            if not np.all(np.isfinite(x)):
                raise system_error(self, "input 'state' is not finite", context)
            index = values(self._goal.Eval(context))[0]
            if not np.isfinite(index):
                raise system_error(self, "input 'goal_index' is not finite", context)
            target = self.targets[int(np.clip(index, 0, len(self.targets) - 1))]
            q = x[: self.model.nq]
            tip = self.model.tip_position(q)
            if self.noise > 0:
                tip = tip + self._rng.normal(0.0, self.noise, 3)
            output.SetFromVector(np.concatenate([tip, self.view_length * self.view(q, target)]))

    return Impl


InspectionView = InspectionView_[None]


def MakeTendrilInspectionDiagram(config: TendrilInspectionConfig) -> Diagram:
    """The KMF inspection loop of ``config`` as a Diagram "tendril_inspection": KMF -> the
    ``TendonPrimitiveIntegrator`` -> the Tendril's tendons (``AddTendril``, displacement
    control) -> the plant, read by ``InspectionView``. Exported outputs: ``task`` (5, what KMF
    reads), ``goal_index`` (1), ``primitive`` (2N [rad/s]), ``motor_positions`` (tendons [m]),
    ``tensions`` (tendons [N]) and ``state`` (the plant's [q, qd]). The model is
    ``diagram.GetSubsystemByName("tendril").model``."""
    if not config.points:
        raise ValueError("TendrilInspectionConfig.points is empty: give the points to inspect")
    builder = DiagramBuilder()
    robot = AddTendril(builder, config.tendril)
    model = robot.model
    integrator = builder.AddNamedSystem(
        "primitive_integrator",
        TendonPrimitiveIntegrator(
            robot.actuation.geometry,
            period=config.tendril.time_step or 0.004,
            pretension=0.5,
        ),
    )
    view = builder.AddNamedSystem(
        "inspection_view",
        InspectionView(
            model,
            [p.target for p in config.points],
            config.view_length,
            config.tracker_noise,
            config.params.seed,
        ),
    )
    n = 2 * model.num_sections
    controller = builder.AddNamedSystem("kmf", KmfController(n, config.goals(), config.params))
    builder.Connect(controller.GetOutputPort("primitive"), integrator.GetInputPort("primitive"))
    builder.Connect(integrator.GetOutputPort("motor_positions"), robot.command_input())
    builder.Connect(robot.plant.GetOutputPort("state"), view.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("goal_index"), view.GetInputPort("goal_index"))
    builder.Connect(view.GetOutputPort("task"), controller.GetInputPort("tip_position"))
    builder.ExportOutput(view.GetOutputPort("task"), "task")
    builder.ExportOutput(controller.GetOutputPort("goal_index"), "goal_index")
    builder.ExportOutput(controller.GetOutputPort("primitive"), "primitive")
    builder.ExportOutput(integrator.GetOutputPort("motor_positions"), "motor_positions")
    builder.ExportOutput(robot.actuation.GetOutputPort("tensions"), "tensions")
    builder.ExportOutput(robot.plant.GetOutputPort("state"), "state")
    diagram = builder.Build()
    diagram.set_name("tendril_inspection")
    return diagram


__all__ = [
    "ENDOSCOPE",
    "InspectionPoint",
    "InspectionView",
    "InspectionView_",
    "MakeTendrilInspectionDiagram",
    "TASK_SIZE",
    "TendonPrimitiveIntegrator",
    "TendonPrimitiveIntegrator_",
    "TendrilInspectionConfig",
    "inspection_points",
    "tip_pose",
]
