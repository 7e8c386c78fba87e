"""What a PCC robot can touch: ``ObstacleConfig`` (a Drake shape placed in the base frame),
``ContactParams`` (the compliant normal force, damping and regularised friction) and
``ContactScene`` (both, with the named scenes of ``SCENES``). Dataclasses that load from YAML
(``config_io``); docs/contact.md."""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Shape, Sphere
from pydrake.math import RigidTransform, RollPitchYaw

from continuum_drake.slave import SurfaceParams
from continuum_drake.validation import (
    require_bool,
    require_choice,
    require_fields,
    require_nonnegative,
    require_positive,
    require_str,
    require_vector,
)

OBSTACLE_SHAPES = ("box", "sphere", "cylinder", "capsule", "mesh")
"""``ObstacleConfig.shape``'s choices."""

SIZES = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "mesh": 1}
"""How many numbers each shape's ``size`` has."""


@dataclass
class ObstacleConfig:
    """One obstacle, fixed in the robot's base frame."""

    name: str = "obstacle"
    shape: str = "box"
    """``OBSTACLE_SHAPES``: "box", "sphere", "cylinder", "capsule" or "mesh" (its convex hull)."""
    size: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.1])
    """[m]: a box's three edge lengths; a sphere's radius; a cylinder's or capsule's radius and
    length (along its z); a mesh's scale [-]."""
    mesh: str = ""
    """A mesh's .obj file (shape "mesh")."""
    position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Its centre in the base frame [m]."""
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Its orientation, roll-pitch-yaw [rad]."""
    friction: float = 0.5
    """Coulomb friction coefficient with the robot [-]."""
    movable: bool = False
    """It translates (keeping its orientation), placed by ``BodyContact``'s ``obstacle_state``
    input (e.g. from a ``GraspObject``); fixed otherwise."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_bool("movable", self.movable)
        require_str("name", self.name, nonempty=True)
        require_choice("shape", self.shape, OBSTACLE_SHAPES)
        require_vector("size", self.size, SIZES[self.shape], accepted="positive numbers [m]")
        for value in self.size:
            require_positive("size", value)
        require_str("mesh", self.mesh)
        if self.shape == "mesh" and not self.mesh:
            raise ValueError(f"obstacle {self.name!r}: shape 'mesh' needs a mesh file")
        require_vector("position", self.position, 3, accepted="a finite 3-vector [m]")
        require_vector("rpy", self.rpy, 3, accepted="a finite 3-vector [rad]")
        require_nonnegative("friction", self.friction)

    def drake_shape(self) -> Shape:
        """The obstacle as a Drake ``Shape``."""
        s = self.size
        if self.shape == "box":
            return Box(*s)
        if self.shape == "sphere":
            return Sphere(s[0])
        if self.shape == "cylinder":
            return Cylinder(s[0], s[1])
        if self.shape == "capsule":
            return Capsule(s[0], s[1])
        return Convex(self.mesh, s[0])

    def pose(self) -> RigidTransform:
        """X_BO: the obstacle's frame in the base frame."""
        return RigidTransform(RollPitchYaw(self.rpy), np.asarray(self.position, dtype=float))


@dataclass
class ContactParams:
    """The compliant contact law between the robot's capsules and the obstacles (and between
    non-adjacent segments of the robot)."""

    stiffness: float = 2000.0
    """Normal stiffness of a contact [N/m]."""
    dissipation: float = 5.0
    """Hunt-Crossley dissipation [s/m]: the normal force is k d (1 + c dd/dt) + b dd/dt, d the
    penetration."""
    damping: float = 0.0
    """Linear damping b [N s/m] of the normal force (above; never pulling): a
    ``PlanarSurface``'s law is k d + b dd/dt."""
    friction_velocity: float = 0.005
    """Regularisation of Coulomb friction [m/s]: the friction force is mu f_n v_t /
    sqrt(|v_t|^2 + v_s^2), full Coulomb well above it."""
    max_force: float = 100.0
    """Largest force of one contact [N]: beyond it the force is scaled down (a deep
    penetration never gives an unbounded push)."""
    self_contact: bool = True
    """Contact between segments that are not neighbours."""
    self_friction: float = 0.3
    """Coulomb friction coefficient between segments [-]."""
    max_contacts: int = 32
    """The per-contact outputs' capacity (further contacts still push; only the largest
    ``max_contacts`` are reported)."""

    def __post_init__(self) -> None:
        require_fields(self)
        for name in ("stiffness", "friction_velocity", "max_force"):
            require_positive(name, getattr(self, name))
        require_nonnegative("dissipation", self.dissipation)
        require_nonnegative("damping", self.damping)
        require_nonnegative("self_friction", self.self_friction)
        require_bool("self_contact", self.self_contact)
        if not (isinstance(self.max_contacts, int) and 1 <= self.max_contacts <= 1024):
            raise ValueError(
                f"max_contacts must be an integer in [1, 1024], got {self.max_contacts!r}"
            )


@dataclass
class ContactScene:
    """Obstacles and the contact law: what ``contact.BodyContact`` makes the robot touch."""

    obstacles: list[ObstacleConfig] = field(default_factory=list)
    params: ContactParams = field(default_factory=ContactParams)

    def __post_init__(self) -> None:
        require_fields(self)
        names = set()
        for k, obstacle in enumerate(self.obstacles):
            if not isinstance(obstacle, ObstacleConfig):
                raise ValueError(f"obstacles[{k}] must be an ObstacleConfig")
            if obstacle.name in names:
                raise ValueError(f"obstacles[{k}]: the name {obstacle.name!r} is used twice")
            names.add(obstacle.name)
        if not isinstance(self.params, ContactParams):
            raise ValueError("params must be ContactParams")

    def require_fixed(self, name: str) -> None:
        """ValueError naming ``name`` when an obstacle is movable (where nothing moves it)."""
        moving = [o.name for o in self.obstacles if o.movable]
        if moving:
            raise ValueError(
                f"{name}: obstacles {moving} are movable, and nothing here gives their "
                "obstacle_state; make them fixed"
            )


def surface_contact_params(surface: SurfaceParams) -> ContactParams:
    """A ``PlanarSurface``'s law k d + b dd/dt as ``ContactParams``: its ``stiffness`` k and
    linear ``damping`` b (no Hunt-Crossley term), without self-contact."""
    return ContactParams(
        stiffness=surface.stiffness, dissipation=0.0, damping=surface.damping, self_contact=False
    )


def surface_scene(
    surface: SurfaceParams, offset: float = 0.0, extent: float = 2.0, friction: float = 0.0
) -> ContactScene:
    """A teleoperation plane (``slave.SurfaceParams``, its normal along an axis) as a Drake box
    ``extent`` [m] on a side, its face ``offset`` [m] behind the plane (``PlanarSurface`` pushes
    the backbone points, ``BodyContact`` the capsules' surfaces: an offset of the segments'
    radius makes the straight robot touch both alike). The contact law is the plane's:
    ``stiffness`` k and linear ``damping`` b (no Hunt-Crossley term); the plane is frictionless
    unless ``friction`` is given. A plane that comes or goes (``since``, ``until``) is an
    error: the obstacles are fixed."""
    if not isinstance(surface, SurfaceParams):
        raise ValueError(f"surface must be SurfaceParams, got {type(surface).__name__}")
    if surface.since is not None or surface.until is not None:
        raise ValueError("surface: a plane with since or until has no fixed obstacle")
    require_nonnegative("offset", offset)
    require_positive("extent", extent)
    normal = np.asarray(surface.normal, dtype=float)
    axis = int(np.argmax(np.abs(normal)))
    if not np.isclose(abs(normal[axis]), 1.0):
        raise ValueError(f"surface.normal must lie along an axis, got {surface.normal}")
    centre = np.asarray(surface.point, dtype=float) - normal * (offset + extent / 2)
    box = ObstacleConfig(
        "plane", "box", [extent] * 3, position=centre.tolist(), friction=float(friction)
    )
    return ContactScene([box], surface_contact_params(surface))


def plane_scene(offset: float = 0.055) -> ContactScene:
    """Experiment 3's plane (x = 0, the solid at x > 0: ``SurfaceParams(normal=[-1, 0, 0])``)
    as a frictionless Drake box with the plane's law, its face ``offset`` [m] behind it (the
    OctArm's thickest radius: the straight arm touches it, as ``plane_as_box``)."""
    return surface_scene(SurfaceParams(point=[0.0, 0.0, 0.0], normal=[-1.0, 0.0, 0.0]), offset)


def wrap_scene(radius: float = 0.03, distance: float = 0.25) -> ContactScene:
    """A horizontal cylinder of ``radius`` [m] along y, ``distance`` [m] along the base's z and
    beside the straight OctArm (its surface 5 mm from the thickest section's, at x = 0.06 m):
    one to wrap the arm around."""
    cylinder = ObstacleConfig(
        "cylinder",
        "cylinder",
        [radius, 0.4],
        position=[radius + 0.06, 0.0, distance],
        rpy=[math.pi / 2, 0.0, 0.0],
        friction=0.5,
    )
    return ContactScene([cylinder])


def corridor_scene(width: float = 0.12, length: float = 0.6) -> ContactScene:
    """Two walls (boxes) ``width`` [m] apart along x, from the base ``length`` [m] along z."""
    walls = [
        ObstacleConfig(
            f"wall_{side}",
            "box",
            [0.05, 0.4, length],
            position=[sign * (width / 2 + 0.025), 0.0, length / 2],
        )
        for side, sign in (("left", -1.0), ("right", 1.0))
    ]
    return ContactScene(walls)


def grasp_scene(
    radius: float = 0.1114, centre: tuple[float, float] = (0.1611, 0.2385)
) -> ContactScene:
    """An object to grasp: a movable cylinder of ``radius`` [m] whose axis is the base's y
    (perpendicular to the bending plane x-z), through (x, z) = ``centre`` [m], friction 0.8,
    without self-contact. The defaults are about the OctArm's grasp study's
    (``experiments.contact.grasp_setup``: centred on its distal section's free curl at the grip
    pressures)."""
    cylinder = ObstacleConfig(
        "object",
        "cylinder",
        [radius, 0.3],
        position=[centre[0], 0.0, centre[1]],
        rpy=[math.pi / 2, 0.0, 0.0],
        friction=0.8,
        movable=True,
    )
    return ContactScene([cylinder], ContactParams(self_contact=False))


SCENES = {
    "plane": plane_scene,
    "wrap": wrap_scene,
    "corridor": corridor_scene,
    "grasp": grasp_scene,
}
"""The named scenes: name -> a function of no required arguments returning a ``ContactScene``."""


__all__ = [
    "OBSTACLE_SHAPES",
    "SCENES",
    "ContactParams",
    "ContactScene",
    "ObstacleConfig",
    "corridor_scene",
    "grasp_scene",
    "plane_scene",
    "surface_contact_params",
    "surface_scene",
    "wrap_scene",
]
