"""The Tendril in Drake (2.3.1, 4.1.3): universal-joint chain, endoscope camera, goal scene.

``tendril_sdf`` writes the Gazebo model of 2.3.1 as SDFormat: per element a universal joint
(axis x for u, axis2 y for v, the excerpt's limits and damping), then one link carrying the
carbon-fibre rod and its spacer disk (the excerpt's fixed joint merged into the link, with the
two inertias combined by Drake's ``SpatialInertia``). ``TendrilScene`` wires, once, the
MultibodyPlant with ``JointSprings`` (the ``jointSpring2`` plugin), a SceneGraph with
RenderEngineVtk, an ``RgbdSensor`` on the tip looking along the backbone (an endoscope), an
empty dark world with one bright goal sphere, optional box obstacles, and optionally Meshcat.
The search problem renders its discrete configurations through it and reuses its one
context (Python systems in a Diagram are never freed in drake 1.51, so build once).

A configuration is a bend angle theta_i [rad] and a bending plane phi_i [rad] per section,
spread evenly over the section's joints by eq. 2.13-2.14: u = -(theta_i / n_i) sin(phi_i),
v = (theta_i / n_i) cos(phi_i). Positive bends in the plane phi = 0 turn the tip towards +x.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, RotationalInertia, SpatialInertia

from continuum_drake.params import TENDRIL, TendrilParams
from continuum_drake.validation import require_bool, require_xml_name


@dataclass(frozen=True)
class Box:
    """A box obstacle in the world: full side lengths ``size`` [m], centre ``center`` [m]."""

    size: tuple
    center: tuple

    def __post_init__(self):
        for name in ("size", "center"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(
                    f"Box.{name} must be 3 finite numbers, got {getattr(self, name)!r}"
                )
        if np.any(np.asarray(self.size, dtype=float) <= 0):
            raise ValueError(f"Box.size must be > 0, got {self.size!r}")


@dataclass(frozen=True)
class EndoscopeCamera:
    """The tip camera: image size [px], vertical field of view [rad], range [m]."""

    width: int = 160
    height: int = 120
    fov_y: float = np.pi / 3
    near: float = 0.01
    far: float = 10.0

    def __post_init__(self):
        if not (int(self.width) == self.width >= 8 and int(self.height) == self.height >= 8):
            raise ValueError(
                f"EndoscopeCamera width and height must be integers >= 8, got "
                f"{self.width} x {self.height}"
            )
        if not 0 < self.fov_y < np.pi:
            raise ValueError(f"EndoscopeCamera.fov_y must be in (0, pi) rad, got {self.fov_y}")
        if not 0 < self.near < self.far:
            raise ValueError(f"EndoscopeCamera needs 0 < near < far, got {self.near}, {self.far}")


ROD_RGBA = (0.1, 0.1, 0.1, 1.0)
SPACER_RGBA = (0.0, 1.0, 1.0, 1.0)
GOAL_RGBA = (1.0, 0.95, 0.6, 1.0)
OBSTACLE_RGBA = (0.4, 0.2, 0.1, 1.0)
"""Colours: the excerpt's dark rods and cyan spacers, a bright goal, dull obstacles."""


def _solid_cylinder(mass, radius, length):
    """Central moments (ixx, iyy, izz) [kg m^2] of a solid cylinder along z."""
    side = mass * (3 * radius**2 + length**2) / 12
    return side, side, mass * radius**2 / 2


def _element_inertia(params, section, inertia):
    """Rod + spacer spatial inertia about the element's base frame (joint) origin."""
    rod_length = params.rod_length(section)
    if inertia == "excerpt":
        rod = RotationalInertia(*params.rod_inertia)
        spacer = RotationalInertia(*params.spacer_inertia)
    elif inertia == "geometric":
        rod = RotationalInertia(*_solid_cylinder(params.rod_mass, params.rod_radius, rod_length))
        spacer = RotationalInertia(
            *_solid_cylinder(params.spacer_mass, params.spacer_radius, params.spacer_length)
        )
    else:
        raise ValueError(f"inertia must be 'excerpt' or 'geometric', got {inertia!r}")
    total = SpatialInertia.MakeFromCentralInertia(params.rod_mass, [0, 0, rod_length / 2], rod)
    total += SpatialInertia.MakeFromCentralInertia(
        params.spacer_mass, [0, 0, rod_length + params.spacer_length / 2], spacer
    )
    return total


def _cylinder(name, length, radius, z, rgba):
    geometry = (
        f"<geometry><cylinder><length>{length:.17g}</length><radius>{radius:.17g}</radius>"
        "</cylinder></geometry>"
    )
    return (
        f'<visual name="{name}"><pose>0 0 {z:.17g} 0 0 0</pose>{geometry}<material><diffuse>'
        f"{' '.join(map(str, rgba))}</diffuse></material></visual>"
        f'<collision name="{name}"><pose>0 0 {z:.17g} 0 0 0</pose>{geometry}</collision>'
    )


def tendril_sdf(
    params: TendrilParams = TENDRIL, inertia: str = "excerpt", name: str = "tendril"
) -> str:
    """SDFormat 1.9 text of the Tendril pointing up (+z) from the world origin.

    Link ``element{k}`` (k = 0 at the base) has its frame at its universal joint ``uj{k}``;
    its rod spans z in [0, rod_length], its spacer the next ``spacer_length``. ``inertia`` is
    "excerpt" (the SDF excerpt's values, as Gazebo ran it) or "geometric" (solid cylinders).
    """
    require_xml_name("name", name)
    parts = [f'<?xml version="1.0"?>\n<sdf version="1.9">\n<model name="{name}">']
    parent, z, k = "world", 0.0, 0
    limit = params.joint_limit
    for section, n in enumerate(params.segments_per_section):
        rod_length = params.rod_length(section)
        M = _element_inertia(params, section, inertia)
        m, c = M.get_mass(), M.get_com()
        I = M.Shift(c).CalcRotationalInertia()  # about the centre of mass
        moments = I.get_moments()
        products = I.get_products()
        inertial = (
            f"<inertial><pose>{c[0]:.17g} {c[1]:.17g} {c[2]:.17g} 0 0 0</pose><mass>{m:.17g}</mass>"
            f"<inertia><ixx>{moments[0]:.17g}</ixx><iyy>{moments[1]:.17g}</iyy><izz>{moments[2]:.17g}</izz>"
            f"<ixy>{products[0]:.17g}</ixy><ixz>{products[1]:.17g}</ixz><iyz>{products[2]:.17g}</iyz>"
            "</inertia></inertial>"
        )
        for _ in range(n):
            link = f"element{k}"
            parts.append(
                f'<link name="{link}"><pose>0 0 {z:.17g} 0 0 0</pose>{inertial}'
                + _cylinder("rod", rod_length, params.rod_radius, rod_length / 2, ROD_RGBA)
                + _cylinder(
                    "spacer",
                    params.spacer_length,
                    params.spacer_radius,
                    rod_length + params.spacer_length / 2,
                    SPACER_RGBA,
                )
                + "</link>"
            )
            axes = "".join(
                f"<{tag}><xyz>{xyz}</xyz><limit><lower>{-limit:.17g}</lower><upper>{limit:.17g}</upper>"
                f"<effort>0</effort></limit><dynamics><damping>{params.joint_damping:.17g}</damping>"
                f"</dynamics></{tag}>"
                for tag, xyz in (("axis", "1 0 0"), ("axis2", "0 1 0"))
            )
            parts.append(
                f'<joint name="uj{k}" type="universal"><parent>{parent}</parent>'
                f"<child>{link}</child>{axes}</joint>"
            )
            parent, z, k = link, z + params.element_length(section), k + 1
    parts.append("</model>\n</sdf>\n")
    return "\n".join(parts)


def parse_tendril(
    plant: MultibodyPlant, params: TendrilParams = TENDRIL, inertia: str = "excerpt"
) -> ModelInstanceIndex:
    """Add ``tendril_sdf(params, inertia)`` to an unfinalized plant and return its model instance.

    Drake's SDFormat parser (1.51) drops the limits of universal joints, so they are set here
    from ``params.joint_limit``; a discrete plant enforces them, a continuous one does not.
    """
    from pydrake.multibody.parsing import Parser

    (model,) = Parser(plant).AddModelsFromString(tendril_sdf(params, inertia), "sdf")
    limit = params.joint_limit
    for k in range(sum(params.segments_per_section)):
        plant.GetJointByName(f"uj{k}", model).set_position_limits([-limit] * 2, [limit] * 2)
    return model


def joint_positions(
    params: TendrilParams, bends: ArrayLike, phis: Optional[ArrayLike] = None
) -> np.ndarray:
    """Universal-joint angles [u_0, v_0, u_1, v_1, ...] [rad] of a configuration.

    ``bends`` holds each section's bend angle theta_i [rad], ``phis`` its bending plane
    phi_i [rad] (default 0: planar bending in x-z), spread evenly over the section's joints
    (eq. 2.13-2.14).
    """
    bends = np.asarray(bends, dtype=float)
    phis = np.zeros_like(bends) if phis is None else np.asarray(phis, dtype=float)
    if bends.shape != (params.num_sections,) or phis.shape != bends.shape:
        raise ValueError(
            f"bends and phis must each have {params.num_sections} entries (one per section), "
            f"got {bends.shape} and {phis.shape}"
        )
    q = []
    for theta, phi, n in zip(bends, phis, params.segments_per_section):
        q.extend([-theta / n * np.sin(phi), theta / n * np.cos(phi)] * n)
    return np.array(q)


class TendrilScene:
    """The Tendril, its tip camera, the goal and obstacles as one Drake Diagram, built once.

    ``goal`` is the goal sphere's centre in the world [m] (the base is at the origin, the
    straight backbone along +z), ``goal_radius`` its radius [m]. ``obstacles`` is a sequence
    of ``Box``. ``time_step`` > 0 makes the plant discrete (joint limits enforced); gravity is
    off by default (the Tendril is a space robot, 4.3.3). With ``meshcat`` the scene is also
    drawn there (``publish``). ``render`` False builds it without the renderer and the camera
    (kinematics and collisions only; no OpenGL context is ever made).

    The diagram exports ``tau`` (generalized force added to the springs' [N m]), ``state``
    and, when it renders, ``color_image`` and ``label_image``.
    """

    def __init__(
        self,
        params=TENDRIL,
        goal=(-0.8, 0.0, 1.0),
        goal_radius=0.08,
        obstacles=(),
        camera=EndoscopeCamera(),
        inertia="excerpt",
        time_step=0.0,
        gravity=False,
        meshcat=None,
        render=True,
    ):
        from pydrake.geometry import Box as DrakeBox
        from pydrake.geometry import (
            ClippingRange,
            CollisionFilterDeclaration,
            ColorRenderCamera,
            DepthRange,
            DepthRenderCamera,
            GeometrySet,
            MakeRenderEngineVtk,
            RenderCameraCore,
            RenderEngineVtkParams,
            Role,
            Sphere,
        )
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import Adder
        from pydrake.systems.sensors import CameraInfo, RgbdSensor

        from continuum_drake.pcc.multibody_chain import JointSprings

        goal = np.asarray(goal, dtype=float)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"goal must be 3 finite numbers [m], got {goal!r}")
        if not goal_radius > 0:
            raise ValueError(f"goal_radius must be > 0 m, got {goal_radius}")
        self.params, self.goal, self.goal_radius = params, goal, float(goal_radius)
        self.obstacles, self.camera = tuple(obstacles), camera

        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
        self._model = parse_tendril(plant, params, inertia)
        world = plant.world_body()
        plant.RegisterVisualGeometry(
            world, RigidTransform(goal), Sphere(goal_radius), "goal", np.array(GOAL_RGBA)
        )
        for i, box in enumerate(self.obstacles):
            X = RigidTransform(np.asarray(box.center, dtype=float))
            shape = DrakeBox(*box.size)
            plant.RegisterVisualGeometry(world, X, shape, f"obstacle{i}", np.array(OBSTACLE_RGBA))
            plant.RegisterCollisionGeometry(
                world, X, shape, f"obstacle{i}", CoulombFriction(0.5, 0.5)
            )
        if not gravity:
            plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
        plant.Finalize()
        self.plant = plant

        # The springs see the plant's [q; v], ordered like joint_positions (uj0 u, uj0 v, ...).
        self._order = np.array(
            [
                plant.GetJointByName(f"uj{k}").position_start() + a
                for k in range(self.num_joints)
                for a in (0, 1)
            ]
        )
        stiffness = np.concatenate(
            [[k] * 2 * n for k, n in zip(params.joint_stiffness, params.segments_per_section)]
        )
        k_plant = np.empty_like(stiffness)
        k_plant[self._order] = stiffness
        springs = builder.AddNamedSystem("joint_springs", JointSprings(k_plant))
        adder = builder.AddNamedSystem("tau_adder", Adder(2, plant.num_velocities()))
        builder.Connect(plant.get_state_output_port(), springs.get_input_port(0))
        builder.Connect(springs.get_output_port(0), adder.get_input_port(0))
        builder.Connect(adder.get_output_port(0), plant.get_applied_generalized_force_input_port())
        builder.ExportInput(adder.get_input_port(1), "tau")
        builder.ExportOutput(plant.get_state_output_port(), "state")
        self.stiffness = stiffness

        # Collisions: only the robot against the obstacles.
        robot = GeometrySet()
        for body_index in plant.GetBodyIndices(self._model):
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(body_index)):
                robot.Add(g)
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(robot)
        )

        require_bool("render", render)
        self.renders = bool(render)
        """Whether the scene has its renderer and camera (``render``)."""
        self.tip_body = plant.GetBodyByName(f"element{self.num_joints - 1}")
        tip_offset = params.element_length(params.num_sections - 1) + 1e-3
        self.X_TC = RigidTransform([0.0, 0.0, tip_offset])
        """Camera pose in the tip element's frame: 1 mm past the last spacer, z along the
        backbone."""
        if self.renders:
            scene_graph.AddRenderer(
                "vtk",
                MakeRenderEngineVtk(RenderEngineVtkParams(default_clear_color=[0.0, 0.0, 0.0])),
            )
            info = CameraInfo(camera.width, camera.height, camera.fov_y)
            core = RenderCameraCore(
                "vtk", info, ClippingRange(camera.near, camera.far), RigidTransform()
            )
            sensor = builder.AddNamedSystem(
                "endoscope",
                RgbdSensor(
                    plant.GetBodyFrameIdOrThrow(self.tip_body.index()),
                    self.X_TC,
                    ColorRenderCamera(core, False),
                    DepthRenderCamera(core, DepthRange(camera.near + 1e-3, camera.far - 1e-3)),
                ),
            )
            builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
            builder.ExportOutput(sensor.color_image_output_port(), "color_image")
            builder.ExportOutput(sensor.label_image_output_port(), "label_image")
        self.meshcat = meshcat
        if meshcat is not None:
            from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

            MeshcatVisualizer.AddToBuilder(
                builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
            )
        self.diagram = builder.Build()
        self.diagram.set_name("tendril_scene")
        self.context = self.diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyContextFromRoot(self.context)
        self._scene_graph = scene_graph
        self._goal_label = None
        self.diagram.GetInputPort("tau").FixValue(self.context, np.zeros(plant.num_velocities()))

    @property
    def num_joints(self) -> int:
        """Universal joints of the whole chain (elements)."""
        return int(sum(self.params.segments_per_section))

    def _set(self, q):
        q = np.asarray(q, dtype=float)
        if q.shape != (2 * self.num_joints,) or not np.all(np.isfinite(q)):
            raise ValueError(
                f"q must be {2 * self.num_joints} finite joint angles [rad], got shape {q.shape}"
            )
        positions = np.empty_like(q)
        positions[self._order] = q
        self.plant.SetPositions(self._plant_context, positions)
        self.plant.SetVelocities(self._plant_context, np.zeros_like(q))

    def render(self, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) uint8 colour image and (H, W) int label image from the tip at joint angles
        q (RuntimeError for a scene built with ``render`` False)."""
        if not self.renders:
            raise RuntimeError("TendrilScene was built with render=False: it has no camera")
        self._set(q)
        color = self.diagram.GetOutputPort("color_image").Eval(self.context)
        label = self.diagram.GetOutputPort("label_image").Eval(self.context)
        return np.array(color.data[:, :, :3], copy=True), np.array(label.data[:, :, 0], copy=True)

    def goal_label(self) -> int:
        """The render label of the goal sphere (for checking image segmentation)."""
        from pydrake.geometry import Role

        inspector = self._scene_graph.model_inspector()
        for g in inspector.GetAllGeometryIds(Role.kPerception):
            if inspector.GetName(g).endswith("goal"):
                return int(inspector.GetPerceptionProperties(g).GetProperty("label", "id"))
        raise RuntimeError("the scene has no goal geometry")

    def in_collision(self, q: ArrayLike) -> bool:
        """True when any part of the robot at joint angles q touches an obstacle."""
        if not self.obstacles:
            return False
        self._set(q)
        query = self._scene_graph.get_query_output_port().Eval(
            self._scene_graph.GetMyContextFromRoot(self.context)
        )
        return bool(query.HasCollisions())

    def tip_pose(self, q: ArrayLike) -> RigidTransform:
        """X_WC: the camera's pose in the world at joint angles q."""
        self._set(q)
        return self.plant.EvalBodyPoseInWorld(self._plant_context, self.tip_body) @ self.X_TC

    def joint_origins(self, q: ArrayLike) -> np.ndarray:
        """(num_joints + 1, 3): each element's joint, then the camera, in the world [m]."""
        self._set(q)
        points = [
            self.plant.EvalBodyPoseInWorld(
                self._plant_context, self.plant.GetBodyByName(f"element{k}")
            ).translation()
            for k in range(self.num_joints)
        ]
        return np.array(points + [self.tip_pose(q).translation()])

    def holding_torque(self, q: ArrayLike) -> np.ndarray:
        """Generalized force [N m] on ``tau`` that holds the springs at q without gravity (the
        tendons' job): tau = K q, in the plant's velocity order."""
        tau = np.empty(2 * self.num_joints)
        tau[self._order] = self.stiffness * np.asarray(q, dtype=float)
        return tau

    def publish(self, q: ArrayLike) -> None:
        """Draw joint angles q in Meshcat (needs ``meshcat`` at construction)."""
        if self.meshcat is None:
            raise RuntimeError("TendrilScene was built without meshcat")
        self._set(q)
        self.diagram.ForcedPublish(self.context)


__all__ = [
    "Box",
    "EndoscopeCamera",
    "tendril_sdf",
    "parse_tendril",
    "joint_positions",
    "TendrilScene",
]
