"""``BodyContact``: compliant contact along a PCC robot's whole body (a capsule per rigid link)
with the obstacles of a ``ContactScene`` and between its own non-adjacent segments, through
Drake's signed-distance queries (docs/contact.md)."""

from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import JacobianWrtVariable, SpatialInertia
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem, ValueProducer

from continuum_drake.contact.scene import ContactScene
from continuum_drake.errors import system_error
from continuum_drake.pcc.model import PccModel
from continuum_drake.pcc.multibody_chain import chain_links, multibody_projection, to_sdf

_FCL_SEPARATING = "should already have been identified as separating"
"""FCL's GJK error for a pair it finds barely apart (``_signed_distances`` skips that pair)."""

_TOUCHING = 1e-9
"""A penetration [m] below which a pair without a defined normal counts as not touching."""


class _ContactsValue(NamedTuple):
    """``BodyContact``'s cache entry: the generalized force (nq), the contacts, and per movable
    obstacle the robot's force on it (3 M) and the friction's slope (M)."""

    tau: np.ndarray
    contacts: list
    pushes: np.ndarray
    slopes: np.ndarray


@dataclass
class Contact:
    """One contact: the point [m] (midway between the two surfaces, base frame), the unit
    normal pushing the robot's body A out, the penetration [m], the force on A [N] (base frame)
    and the names of the two geometries."""

    point: np.ndarray
    normal: np.ndarray
    penetration: float
    force: np.ndarray
    body: str
    other: str


class _GeometryScratch:
    """A context of ``BodyContact``'s plant-and-SceneGraph diagram, one per context of the
    system (kept in a cache entry, as ``pcc.multibody_chain.PlantScratch``)."""

    def __init__(self, diagram, plant) -> None:
        self.diagram, self.plant = diagram, plant
        self.context = diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)

    def __deepcopy__(self, memo: dict) -> "_GeometryScratch":
        return _GeometryScratch(self.diagram, self.plant)


class BodyContact(LeafSystem):
    """Contact forces along the whole robot.

    .. pydrake_system::

        name: BodyContact
        input_ports:
        - state
        output_ports:
        - generalized_force
        - contact_points
        - contact_forces
        - contact_count
        - contact_force

    Every rigid link of ``model`` carries a capsule (its cylinder's radius and length, rounded
    ends: ``to_sdf(collision="capsule")``) in an internal MultibodyPlant and SceneGraph; the
    ``scene``'s obstacles are anchored there. From ``state`` [q; qd] (2 nq) the signed-distance
    query (``QueryObject.ComputeSignedDistancePairwiseClosestPoints``) finds every penetrating
    pair: capsule-obstacle, and capsule-capsule between segments that are not neighbours when
    ``params.self_contact``. Each pushes its two bodies apart at the midpoint c of the closest
    points along the normal n: f_n = max(0, k d (1 + c_d dd/dt) + b dd/dt) (Hunt-Crossley; d the
    penetration, k ``stiffness``, c_d ``dissipation``, b ``damping``), plus regularised Coulomb
    friction -mu f_n v_t / sqrt(|v_t|^2 + v_s^2) on the relative sliding velocity v_t of the two
    bodies' points at c; the force's norm is at most ``max_force``. ``generalized_force`` (nq) =
    sum_k J_A(c_k)^T f_k - J_B(c_k)^T f_k (Drake's translational Jacobians projected onto q:
    ``PccPlant.external_forces``). ``contact_points`` and ``contact_forces`` (3 x
    ``max_contacts``, base frame [m], [N] on the robot's body A, the largest first, zeros beyond
    ``contact_count``); ``contact_count`` (1); ``contact_force`` (1) the sum of the normal
    forces from obstacles [N] (self-contact left out). The ports ``generalized_force`` and
    ``contact_force`` are ``slave.PlanarSurface``'s: a loop takes either. With ``movable``
    obstacles (M of them, in the scene's order): input ``obstacle_state`` (6 M: each one's
    displacement from its configured position [m] and its velocity [m/s], base frame), outputs
    ``obstacle_forces`` (3 M: the robot's force on each [N]) and ``obstacle_friction_slope`` (M:
    sum mu f_n / sqrt(|v_t|^2 + v_s^2) [N s/m], the regularised friction's slope, for an
    implicit step of the obstacle's motion). float only. A non-finite input raises
    ``SimulationError`` naming the port."""

    def __init__(self, model: PccModel, scene: ContactScene = ContactScene()) -> None:
        LeafSystem.__init__(self)
        if not isinstance(model, PccModel):
            raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
        if not isinstance(scene, ContactScene):
            raise ValueError(f"scene must be a ContactScene, got {type(scene).__name__}")
        self.model, self.scene, self.params = model, scene, scene.params
        self._diagram, self._plant, self._names = self._build(model, scene)
        self._P, self._p0 = multibody_projection(model)
        nq, m = model.nq, self.params.max_contacts
        self._state = self.DeclareVectorInputPort("state", 2 * nq)
        moving = len(self._movable)
        self._obstacle_state = (
            self.DeclareVectorInputPort("obstacle_state", 6 * moving) if moving else None
        )
        self._scratch = self.DeclareCacheEntry(
            "geometry_scratch",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_GeometryScratch(self._diagram, self._plant)),
                calc=lambda context, value: None,
            ),
            prerequisites_of_calc={self.nothing_ticket()},
        )
        self._contacts = self.DeclareCacheEntry(
            "contacts",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(
                    _ContactsValue(np.zeros(nq), [], np.zeros(3 * moving), np.zeros(moving))
                ),
                calc=self._calc_contacts,
            ),
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )

        def vector(name, size, fill):
            self.DeclareVectorOutputPort(
                name,
                size,
                lambda context, out: out.SetFromVector(fill(*self._value(context)[:2])),
                prerequisites_of_calc={self._contacts.ticket()},
            )

        vector("generalized_force", nq, lambda tau, contacts: tau)
        vector("contact_points", 3 * m, lambda tau, c: self._stack([x.point for x in c]))
        vector("contact_forces", 3 * m, lambda tau, c: self._stack([x.force for x in c]))
        vector("contact_count", 1, lambda tau, c: [float(len(c))])
        vector(
            "contact_force",
            1,
            lambda tau, c: [
                float(sum(x.force @ x.normal for x in c if x.other not in self._robot_names))
            ],
        )
        if moving:
            for name, field, size in (
                ("obstacle_forces", "pushes", 3 * moving),
                ("obstacle_friction_slope", "slopes", moving),
            ):
                self.DeclareVectorOutputPort(
                    name,
                    size,
                    lambda context, out, field=field: out.SetFromVector(
                        getattr(self._value(context), field)
                    ),
                    prerequisites_of_calc={self._contacts.ticket()},
                )

    # ------------------------------------------------------------------ the internal scene
    def _build(self, model, scene):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        Parser(plant).AddModelsFromString(
            to_sdf(model, joint_damping=False, collision="capsule"), "sdf"
        )
        names = {}
        links = [link["name"] for link in chain_links(model) if link["cylinder"] is not None]
        robot = []
        for name in links:
            body = plant.GetBodyByName(name)
            for g in plant.GetCollisionGeometriesForBody(body):
                names[g] = name
                robot.append((name, g))
        self._friction, self._movable = {}, []
        instance = (
            plant.AddModelInstance("obstacles") if any(o.movable for o in scene.obstacles) else None
        )
        for obstacle in scene.obstacles:
            mu = obstacle.friction
            body, pose = plant.world_body(), obstacle.pose()
            if obstacle.movable:  # a free body of its own, placed from obstacle_state
                body = plant.AddRigidBody(
                    f"obstacle_{obstacle.name}",
                    instance,
                    SpatialInertia.SolidSphereWithMass(1.0, 0.1),
                )
                pose = RigidTransform()
            g = plant.RegisterCollisionGeometry(
                body, pose, obstacle.drake_shape(), obstacle.name, CoulombFriction(mu, mu)
            )
            names[g] = obstacle.name
            self._friction[g] = mu
            if obstacle.movable:
                self._movable.append((obstacle, body, g))
        plant.Finalize()
        self._robot_instance = plant.GetBodyByName(links[0]).model_instance()
        floating = set()
        for _, body, _ in self._movable:
            start = body.floating_velocities_start_in_v()
            floating.update(range(start, start + 6))
        self._robot_v = np.array([i for i in range(plant.num_velocities()) if i not in floating])
        manager = scene_graph.collision_filter_manager()
        ids = [g for _, g in robot]
        cylinders = [
            link["cylinder"] for link in chain_links(model) if link["cylinder"] is not None
        ]
        excluded = self.excluded_pairs(cylinders, scene.params.self_contact)
        for i, j in excluded:
            manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet([ids[i], ids[j]])))
        self._robot_geometries = set(ids)
        self._robot_names = set(links)
        obstacles = [g for g in names if g not in self._robot_geometries]
        if len(obstacles) > 1:  # obstacles never touch each other (movable ones would)
            manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(obstacles)))
        # Every pair the query may touch: for the pair-by-pair fallback (_signed_distances).
        excluded = set(excluded)
        self._pairs = [(a, b) for a in ids for b in obstacles] + [
            (ids[i], ids[j])
            for i in range(len(ids))
            for j in range(i + 1, len(ids))
            if (i, j) not in excluded
        ]
        return builder.Build(), plant, names

    @staticmethod
    def excluded_pairs(cylinders: list, self_contact: bool) -> list[tuple[int, int]]:
        """The pairs (i, j) of the robot's links whose capsules never count as touching: all,
        without self-contact; else neighbours, and links whose straight gap (the lengths of the
        links between) is under 1.5 times their radii summed (the rounded ends of short links
        overlap there, and bending brings them closer)."""
        pairs = []
        for i in range(len(cylinders)):
            for j in range(i + 1, len(cylinders)):
                between = sum(c[0] for c in cylinders[i + 1 : j])
                near = between < 1.5 * (cylinders[i][2] + cylinders[j][2])
                if not self_contact or j == i + 1 or near:
                    pairs.append((i, j))
        return pairs

    # ------------------------------------------------------------------ evaluation
    def _value(self, context):
        return self._contacts.Eval(context)

    def _stack(self, vectors):
        out = np.zeros(3 * self.params.max_contacts)
        for k, v in enumerate(vectors[: self.params.max_contacts]):
            out[3 * k : 3 * k + 3] = v
        return out

    def contacts(self, context: Context) -> list[Contact]:
        """The contacts at ``context``'s state, the largest force first."""
        return self._value(context).contacts

    def _signed_distances(self, query) -> list:
        """The penetrating pairs' signed distances: SceneGraph's broadphase query or, when its
        narrow phase (FCL's GJK, e.g. capsule-cylinder) throws at a pair that barely touches,
        pair by pair, a pair that throws counting as not touching (FCL's error is that the pair
        should have been found separate)."""
        try:
            return query.ComputeSignedDistancePairwiseClosestPoints(0.0)
        except RuntimeError as error:
            if _FCL_SEPARATING not in str(error):
                raise
        found = []
        for a, b in self._pairs:
            try:
                found.append(query.ComputeSignedDistancePairClosestPoints(a, b))
            except RuntimeError as error:
                if _FCL_SEPARATING not in str(error):
                    raise RuntimeError(
                        f"BodyContact: the signed distance of {self._names[a]!r} and "
                        f"{self._names[b]!r} failed: {error}"
                    ) from error
        return found

    def _calc_contacts(self, context, value) -> None:
        x = self._state.Eval(context)
        if not np.all(np.isfinite(x)):
            raise system_error(self, "input 'state' is not finite", context, str(x))
        nq = self.model.nq
        q, qd = x[:nq], x[nq:]
        scratch = self._scratch.get_mutable_cache_entry_value(context).GetMutableValueOrThrow()
        plant, pc = self._plant, scratch.plant_context
        robot = self._robot_instance
        plant.SetPositions(pc, robot, self._P @ q + self._p0)
        plant.SetVelocities(pc, robot, self._P @ qd)
        moving = {}
        if self._movable:
            y = self._obstacle_state.Eval(context)
            if not np.all(np.isfinite(y)):
                raise system_error(self, "input 'obstacle_state' is not finite", context, str(y))
            for k, (obstacle, body, g) in enumerate(self._movable):
                displacement, velocity = y[6 * k : 6 * k + 3], y[6 * k + 3 : 6 * k + 6]
                pose = obstacle.pose()
                plant.SetFreeBodyPose(
                    pc, body, RigidTransform(pose.rotation(), pose.translation() + displacement)
                )
                plant.SetFreeBodySpatialVelocity(pc, body, SpatialVelocity(np.zeros(3), velocity))
                moving[g] = k
        v = plant.GetVelocities(pc)
        query = plant.get_geometry_query_input_port().Eval(pc)
        inspector = query.inspector()
        p = self.params
        tau = np.zeros(nq)
        pushes = np.zeros(3 * len(self._movable))
        slopes = np.zeros(len(self._movable))
        found = []
        world = plant.world_frame()
        for pair in self._signed_distances(query):
            if pair.distance >= 0.0:
                continue
            a, b, n = pair.id_A, pair.id_B, np.asarray(pair.nhat_BA_W)
            if a not in self._robot_geometries:  # keep the robot's geometry as A
                a, b, n = b, a, -n
                p_a, p_b = pair.p_BCb, pair.p_ACa
            else:
                p_a, p_b = pair.p_ACa, pair.p_BCb
            depth = -pair.distance
            if not np.all(np.isfinite(n)):
                # SceneGraph leaves the normal undefined for shapes that only just touch.
                if depth <= _TOUCHING:
                    continue
                raise system_error(
                    self,
                    f"no contact normal between {self._names[a]!r} and "
                    f"{self._names[b]!r} at depth {depth:.3g} m",
                    context,
                    str(q),
                )
            frame_a = plant.GetBodyFromFrameId(inspector.GetFrameId(a)).body_frame()
            frame_b = plant.GetBodyFromFrameId(inspector.GetFrameId(b)).body_frame()
            X_WA = plant.CalcRelativeTransform(pc, world, frame_a)
            X_WB = plant.CalcRelativeTransform(pc, world, frame_b)
            # The geometry's closest points are in the geometry frames: into the bodies' frames.
            X_AG = inspector.GetPoseInFrame(a)
            X_BG = inspector.GetPoseInFrame(b)
            c_w = 0.5 * (X_WA.multiply(X_AG.multiply(p_a)) + X_WB.multiply(X_BG.multiply(p_b)))
            J_a = plant.CalcJacobianTranslationalVelocity(
                pc, JacobianWrtVariable.kV, frame_a, X_WA.inverse().multiply(c_w), world, world
            )
            J_b = plant.CalcJacobianTranslationalVelocity(
                pc, JacobianWrtVariable.kV, frame_b, X_WB.inverse().multiply(c_w), world, world
            )
            relative = (J_a - J_b) @ v
            normal_speed = relative @ n  # > 0: separating
            rate = -normal_speed  # dd/dt
            f_n = max(0.0, p.stiffness * depth * (1.0 + p.dissipation * rate) + p.damping * rate)
            slide = relative - normal_speed * n
            mu = p.self_friction if b in self._robot_geometries else self._friction[b]
            scale = 1.0 / np.sqrt(slide @ slide + p.friction_velocity**2)
            force = f_n * n - mu * f_n * scale * slide
            size, clip = np.linalg.norm(force), 1.0
            if size > p.max_force:
                clip = p.max_force / size
                force *= clip
            tau += self._P.T @ ((J_a - J_b)[:, self._robot_v].T @ force)
            if b in moving:
                k = moving[b]
                pushes[3 * k : 3 * k + 3] -= force
                slopes[k] += clip * mu * f_n * scale
            found.append(Contact(c_w, n, depth, force, self._names[a], self._names[b]))
        found.sort(key=lambda c: -float(np.linalg.norm(c.force)))
        value.set_value(_ContactsValue(tau, found, pushes, slopes))


def AddBodyContact(
    builder: DiagramBuilder,
    plant: LeafSystem,
    scene: ContactScene,
    name: str = "body_contact",
    model: Optional[PccModel] = None,
) -> BodyContact:
    """Add a ``BodyContact`` ``name`` on ``plant``'s state (a ``PccPlant``; its ``model``
    unless given). Its ``generalized_force`` is left for the caller (``external_forces``,
    summed with other loads)."""
    contact = builder.AddNamedSystem(name, BodyContact(model or plant.model, scene))
    builder.Connect(plant.GetOutputPort("state"), contact.GetInputPort("state"))
    return contact


__all__ = ["AddBodyContact", "BodyContact", "Contact"]
