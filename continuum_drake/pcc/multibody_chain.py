"""The PCC robot as a Drake ``MultibodyPlant`` chain (2.3.1): its SDFormat text, the plant
parsed from it, the projection of the PCC coordinates onto the plant's, and the joint springs.

``to_sdf(model)`` writes the chain in the style of the dissertation's Gazebo model: one
universal joint per segment (axis 1 = x for u, axis 2 = y for v, with limits and damping),
and cylinder links with visual, collision and inertia. An extensible section adds, per
segment, a massless link after the universal joint and a prismatic joint along z; its
displacement is the segment's extension l_j - l0_j, so q_mbp = B q + b0 - l0 (see
``multibody_projection``).

Drake's parser ignores ``<spring_stiffness>`` on universal joints and takes one damping
value for both axes, so ``JointSprings`` (the ``jointSpring2`` plugin, Fig. 2.13) applies
-K (q - q_rest) on every axis (and the damping difference when b_v != b_u) through the
plant's applied generalized force input. ``PccPlant``'s "multibody" dynamics use
``internal_plant`` and ``multibody_projection``; the file writers of
``continuum_drake.multibody`` (URDF, MJCF, Jones) use ``chain_links``.
"""

import sys
from collections.abc import Sequence
from typing import Any, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import (
    CacheEntry,
    Context,
    Diagram,
    DiagramBuilder,
    LeafSystem_,
    ValueProducer,
)
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, values
from continuum_drake.errors import system_error
from continuum_drake.pcc.model import ROT_X, ROT_Y, SLIDE, PccModel
from continuum_drake.validation import require_xml_name

JOINT_LIMIT = np.pi
"""Universal-joint limit written into the SDF [rad] (continuous plants do not enforce it)."""


def _inertial(mass, ixx, iyy, izz, z):
    return (
        f"<inertial><pose>0 0 {z:.17g} 0 0 0</pose><mass>{mass:.17g}</mass><inertia>"
        f"<ixx>{ixx:.17g}</ixx><iyy>{iyy:.17g}</iyy><izz>{izz:.17g}</izz>"
        "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>"
    )


def _axis(tag, xyz, damping, lower=-JOINT_LIMIT, upper=JOINT_LIMIT):
    return (
        f"<{tag}><xyz>{xyz}</xyz><limit><lower>{lower:.17g}</lower><upper>{upper:.17g}</upper>"
        f"<effort>0</effort></limit><dynamics><damping>{damping:.17g}</damping>"
        f"</dynamics></{tag}>"
    )


def segment_end_offset(model: PccModel) -> np.ndarray:
    """Distance [m] along z from link ``seg{j}``'s frame to segment j's end, per segment: l0 at
    the base placement (the frame sits at the segment's base), l0/2 at the midpoint (at its
    joint)."""
    scale = 1.0 if model.joint_placement == "base" else 0.5
    return model.segment_rest_length * scale


def chain_links(model: PccModel, joint_damping: bool = True) -> list[dict[str, Any]]:
    """The multibody chain of a ``PccModel`` as plain data, base to tip, for the file writers.

    One dict per link: ``name``; ``z``, its frame on the base's z axis in the straight rest
    configuration [m]; ``joint``, the joint from the previous link (or ``world``) as (kind, name,
    lower, upper, damping) with kind "universal" (about x then y), "prismatic" (along z, its
    displacement the length minus the rest length) or "fixed"; ``inertial`` (mass [kg], principal
    inertias [kg m^2], centre-of-mass z in the link frame [m]) or None for a massless link;
    ``cylinder`` (length, centre z, radius [m], section) or None.

    Base placement, per segment: ``seg{j}`` on universal ``uv{j}`` at the segment's base (and, when
    extensible, the massless ``ext{j}`` then prismatic ``s{j}``). Midpoint: the half ``low{j}`` on
    ``a{j}`` (fixed, or prismatic when extensible), then universal ``uv{j}`` at the midpoint, then
    (``ext{j}``, ``s{j}``) the half ``seg{j}``, both half-cylinders as ``PccModel.body_*``.
    """
    links = []
    n = model.segments_per_section
    midpoint = model.joint_placement == "midpoint"
    slides = 2 if midpoint else 1
    z = 0.0
    for j in range(model.num_segments):
        i = model.segment_section[j]
        sec = model.sections[i]
        l0, r = model.segment_rest_length[j], model.segment_radius[j]
        b_u = sec.b_u * n / 2.0 if joint_damping else 0.0
        piece = l0 / slides
        if model.extensible:
            lower, upper = sec.s_min / (n * slides) - piece, sec.s_max / (n * slides) - piece
        bodies = [b for b in range(model.num_bodies) if model.body_segment[b] == j]
        if midpoint:
            z_joint = z + piece
            low = bodies[0]
            links.append(
                {
                    "name": f"low{j}",
                    "z": z_joint,
                    "joint": ("prismatic", f"a{j}", lower, upper, 0.0)
                    if model.extensible
                    else ("fixed", f"a{j}", 0.0, 0.0, 0.0),
                    "inertial": (model.body_mass[low], model.body_inertia[low], -piece / 2),
                    "cylinder": (piece, -piece / 2, r, i),
                }
            )
            com, centre = piece / 2, piece / 2
        else:
            z_joint = z
            com, centre = l0 / 2, l0 / 2
        last = bodies[-1]
        seg = {
            "name": f"seg{j}",
            "z": z_joint,
            "inertial": (model.body_mass[last], model.body_inertia[last], com),
            "cylinder": (piece, centre, r, i),
        }
        if model.extensible:
            links.append(
                {
                    "name": f"ext{j}",
                    "z": z_joint,
                    "joint": ("universal", f"uv{j}", -JOINT_LIMIT, JOINT_LIMIT, b_u),
                    "inertial": None,
                    "cylinder": None,
                }
            )
            seg["joint"] = ("prismatic", f"s{j}", lower, upper, 0.0)
        else:
            seg["joint"] = ("universal", f"uv{j}", -JOINT_LIMIT, JOINT_LIMIT, b_u)
        links.append(seg)
        z += l0
    return links


def sdf_inertial(inertial: Optional[tuple[float, Sequence[float], float]]) -> str:
    """The SDF ``<inertial>`` of a ``chain_links`` entry's ``inertial`` (mass [kg], principal
    inertias [kg m^2], centre-of-mass z [m]); a massless one for None."""
    if inertial is None:
        return _inertial(0.0, 0.0, 0.0, 0.0, 0.0)
    mass, (ixx, iyy, izz), z = inertial
    return _inertial(mass, ixx, iyy, izz, z)


COLLISION_SHAPES = ("cylinder", "capsule")
"""``to_sdf``'s collision shapes of a link."""


def to_sdf(
    model: PccModel,
    name: str = "pcc_robot",
    joint_damping: bool = True,
    collision: str = "cylinder",
) -> str:
    """SDFormat 1.9 text of a ``PccModel``'s chain (fixed to the world at the base).

    The links of ``chain_links``: at the base placement link ``seg{j}``'s frame is at segment
    j's base in the straight rest configuration, its centre of mass l0/2 along z (eq. 3.9
    inertia about it); at the midpoint the halves ``low{j}`` and ``seg{j}`` have their frames at
    the joint. With ``joint_damping=False`` the joints carry no damping (for callers that
    apply it). ``collision`` ("cylinder" or "capsule", ``COLLISION_SHAPES``) is each link's
    collision geometry: its visual cylinder, or a capsule of that cylinder's radius and length
    (rounded ends that reach r beyond it, as contact along the body wants).
    """
    require_xml_name("name", name)
    if collision not in COLLISION_SHAPES:
        raise ValueError(f"collision must be one of {COLLISION_SHAPES}, got {collision!r}")
    parts = [f'<?xml version="1.0"?>\n<sdf version="1.9">\n<model name="{name}">']
    parent = "world"
    for link in chain_links(model, joint_damping):
        body = (
            f'<link name="{link["name"]}"><pose>0 0 {link["z"]:.17g} 0 0 0</pose>'
            + sdf_inertial(link["inertial"])
        )
        if link["cylinder"] is not None:
            length, centre, r, section = link["cylinder"]
            geometry = (
                f"<geometry><cylinder><length>{length:.17g}</length><radius>{r:.17g}</radius>"
                "</cylinder></geometry>"
            )
            shade = 0.25 + 0.5 * (section % 2)
            collides = geometry.replace("cylinder>", collision + ">")
            body += (
                f'<visual name="visual"><pose>0 0 {centre:.17g} 0 0 0</pose>{geometry}'
                f"<material><diffuse>{shade} {shade} 0.8 1</diffuse></material></visual>"
                f'<collision name="collision"><pose>0 0 {centre:.17g} 0 0 0</pose>{collides}'
                "</collision>"
            )
        parts.append(body + "</link>")
        kind, joint, lower, upper, damping = link["joint"]
        head = (
            f'<joint name="{joint}" type="{kind}"><parent>{parent}</parent>'
            f"<child>{link['name']}</child>"
        )
        if kind == "universal":
            # Damping: Drake uses one value for both universal axes; JointSprings adds b_v - b_u.
            head += _axis("axis", "1 0 0", damping, lower, upper) + _axis(
                "axis2", "0 1 0", damping, lower, upper
            )
        elif kind == "prismatic":
            head += _axis("axis", "0 0 1", damping, lower, upper)
        parts.append(head + "</joint>")
        parent = link["name"]
    parts.append("</model>\n</sdf>\n")
    return "\n".join(parts)


def multibody_coordinates(model: PccModel) -> list[int]:
    """Full-joint indices of the SDF plant's coordinates, in order (translations only when
    extensible)."""
    return [f for f, kind in enumerate(model.full_kind) if kind != SLIDE or model.extensible]


def multibody_projection(model: PccModel) -> tuple[np.ndarray, np.ndarray]:
    """(P, p0) with q_mbp = P q + p0 and qd_mbp = P qd for the plant parsed from ``to_sdf``.

    Non-extensible: q_mbp = q. Extensible: per segment (u, v, l - l0) at the base placement,
    (l/2 - l0/2, u, v, l/2 - l0/2) at the midpoint, l = s / n.
    """
    if not model.extensible:
        return np.eye(model.nq), np.zeros(model.nq)
    rows = multibody_coordinates(model)
    return model.B[rows].copy(), -model.full_rest_length[rows]


def joint_spring_parameters(model: PccModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-MBP-coordinate stiffness, extra damping (beyond the SDF's) and rest positions."""
    n = model.segments_per_section
    translations = n * (2 if model.joint_placement == "midpoint" else 1)
    k, extra_b = [], []
    for f in multibody_coordinates(model):
        sec = model.sections[
            model.segment_section[f // (model.full_kind.size // model.num_segments)]
        ]
        if model.full_kind[f] == ROT_X:
            k.append(sec.k_u * n / 2.0)
            extra_b.append(0.0)
        elif model.full_kind[f] == ROT_Y:
            k.append(sec.k_v * n / 2.0)
            extra_b.append((sec.b_v - sec.b_u) * n / 2.0)
        else:
            # The section's axial spring k_s (s - L) acts on s, the sum of its translations:
            # m springs in series of m k_s each give k_s on the sum.
            k.append(sec.k_s * translations)
            extra_b.append(sec.b_s * translations)
    return np.array(k), np.array(extra_b), np.zeros(len(k))


@TemplateSystem.define("JointSprings_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def JointSprings_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The ``jointSpring2`` plugin (Fig. 2.13): torsional springs on every joint axis.

        .. pydrake_system::

            name: JointSprings
            input_ports:
            - state
            output_ports:
            - generalized_force

        ``state`` is the MultibodyPlant's [q; v]; ``generalized_force`` = -K (q - q_rest) - D v
        [N m or N], for the plant's applied generalized force input.
        """

        def _construct(self, stiffness, damping=None, rest=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._copy_arguments = dict(stiffness=stiffness, damping=damping, rest=rest)
            self.stiffness = np.asarray(stiffness, dtype=float)
            n = self.stiffness.size
            self.damping = np.zeros(n) if damping is None else np.asarray(damping, dtype=float)
            self.rest = np.zeros(n) if rest is None else np.asarray(rest, dtype=float)
            for name, x in (
                ("stiffness", self.stiffness),
                ("damping", self.damping),
                ("rest", self.rest),
            ):
                if x.shape != (n,) or not np.all(np.isfinite(x)):
                    raise ValueError(f"{name} must be a finite vector of length {n}")
            self.DeclareVectorInputPort("state", 2 * n)
            self.DeclareVectorOutputPort("generalized_force", n, self._calc)

        def _calc(self, context, output):
            x = self.get_input_port(0).Eval(context)
            if not all_finite(x):
                raise system_error(
                    self, "input port 'state' is not finite", context, str(values(x))
                )
            n = self.stiffness.size
            output.SetFromVector(-self.stiffness * (x[:n] - self.rest) - self.damping * x[n:])

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, **other._copy_arguments, converter=converter)

    return Impl


JointSprings = JointSprings_[None]


def parse_plant(
    model: PccModel, plant: MultibodyPlant, joint_damping: bool = True
) -> MultibodyPlant:
    """Parse ``to_sdf(model)`` into an unfinalized plant, set gravity, and finalize it."""
    Parser(plant).AddModelsFromString(to_sdf(model, joint_damping=joint_damping), "sdf")
    plant.mutable_gravity_field().set_gravity_vector(model.gravity)
    plant.Finalize()
    return plant


def add_plant_and_springs(
    model: PccModel, builder: DiagramBuilder, time_step: float
) -> tuple[MultibodyPlant, JointSprings]:
    """Add the robot's plant (with SceneGraph, no self-contact) and its ``JointSprings``
    ("joint_springs", fed the plant's state; its output left unconnected). Returns both."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    parse_plant(model, plant)
    # The PCC model has no self-contact. Drake filters contact between bodies joined by a joint,
    # but in an extensible chain the massless ext{j} link separates seg{j-1} from seg{j}, whose
    # cylinders then overlap at every bent joint: exclude contact within the robot.
    geometries = GeometrySet(
        [
            g
            for link in chain_links(model)
            if link["cylinder"] is not None
            for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(link["name"]))
        ]
    )
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(geometries)
    )
    k, extra_b, rest = joint_spring_parameters(model)
    springs = builder.AddSystem(JointSprings(k, extra_b, rest))
    springs.set_name("joint_springs")
    builder.Connect(plant.get_state_output_port(), springs.get_input_port(0))
    return plant, springs


def make_multibody_plant(
    model: PccModel, builder: DiagramBuilder, time_step: float = 0.0
) -> MultibodyPlant:
    """Add the robot as a MultibodyPlant (with SceneGraph), gravity and JointSprings.

    The springs (system "joint_springs") drive the plant's applied generalized force
    input. Returns the plant. For an extra generalized-force input use
    ``make_multibody_diagram``.
    """
    plant, _ = add_plant_and_springs(model, builder, time_step)
    builder.Connect(
        builder.GetSubsystemByName("joint_springs").get_output_port(0),
        plant.get_applied_generalized_force_input_port(),
    )
    return plant


def make_multibody_diagram(
    model: PccModel, time_step: float = 0.0
) -> tuple[Diagram, MultibodyPlant]:
    """A Diagram of the robot in MultibodyPlant with springs and an exported ``tau`` input.

    ``tau`` (size plant.num_velocities()) is added to the springs' force and applied as
    generalized force. Returns (diagram, plant).
    """
    from pydrake.systems.primitives import Adder

    builder = DiagramBuilder()
    plant, springs = add_plant_and_springs(model, builder, time_step)
    adder = builder.AddSystem(Adder(2, plant.num_velocities()))
    builder.Connect(springs.get_output_port(0), adder.get_input_port(0))
    builder.Connect(adder.get_output_port(0), plant.get_applied_generalized_force_input_port())
    builder.ExportInput(adder.get_input_port(1), "tau")
    builder.ExportOutput(plant.get_state_output_port(), "state")
    return builder.Build(), plant


def internal_plant(model: PccModel) -> MultibodyPlant:
    """A finalized MultibodyPlant<double> of the model without SceneGraph or joint damping,
    for algebra (the caller applies springs and dampers)."""
    return parse_plant(model, MultibodyPlant(0.0), joint_damping=False)


class PlantScratch:
    """Scratch space of a system that evaluates a ``MultibodyPlant`` inside its own
    calculations: a context of ``plant`` and, with ``fix_applied``, its applied generalized
    force input fixed (``applied``). ``DeclarePlantScratch`` keeps one in a cache entry of each
    context of the system, as Drake's ``InverseDynamics`` keeps its plant context, so contexts
    and their clones share nothing. A copy is a fresh scratch (it holds no state). The entry is
    never computed, so it stays writable; a context whose cache is frozen (``FreezeCache``)
    cannot lend it."""

    def __init__(self, plant: MultibodyPlant, fix_applied: bool = False) -> None:
        self.plant, self.fix_applied = plant, fix_applied
        self.context = plant.CreateDefaultContext()
        self.applied = None
        if fix_applied:
            self.applied = plant.get_applied_generalized_force_input_port().FixValue(
                self.context, np.zeros(plant.num_velocities())
            )

    def __deepcopy__(self, memo: dict) -> "PlantScratch":
        return PlantScratch(self.plant, self.fix_applied)


def DeclarePlantScratch(
    system: LeafSystem_, plant: MultibodyPlant, fix_applied: bool = False
) -> CacheEntry:
    """Declare on ``system`` the cache entry "multibody_scratch" holding a ``PlantScratch`` of
    ``plant`` per context; read it with ``plant_scratch``."""
    return system.DeclareCacheEntry(
        "multibody_scratch",
        ValueProducer(
            allocate=lambda: AbstractValue.Make(PlantScratch(plant, fix_applied)),
            calc=lambda context, value: None,
        ),
        prerequisites_of_calc={system.nothing_ticket()},
    )


def projected_dynamics(
    plant: MultibodyPlant,
    context: Context,
    P: np.ndarray,
    p0: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M(q), C(q, qd) qd, tau_g(q)) of a ``PccModel`` at (q, qd) [q layout], from ``plant``
    (``internal_plant``) with ``context`` (a ``PlantScratch``'s) and ``multibody_projection``'s
    (P, p0): Drake's mass matrix, bias term and gravity generalized forces projected onto q."""
    plant.SetPositionsAndVelocities(context, np.concatenate([P @ q + p0, P @ qd]))
    return (
        P.T @ plant.CalcMassMatrix(context) @ P,
        P.T @ plant.CalcBiasTerm(context),
        P.T @ plant.CalcGravityGeneralizedForces(context),
    )


def plant_scratch(entry: CacheEntry, context: Context) -> PlantScratch:
    """The ``PlantScratch`` of ``context`` kept in ``entry`` (``DeclarePlantScratch``)."""
    return entry.get_mutable_cache_entry_value(context).GetMutableValueOrThrow()


__all__ = [
    "COLLISION_SHAPES",
    "JOINT_LIMIT",
    "DeclarePlantScratch",
    "PlantScratch",
    "plant_scratch",
    "projected_dynamics",
    "JointSprings",
    "JointSprings_",
    "add_plant_and_springs",
    "chain_links",
    "internal_plant",
    "joint_spring_parameters",
    "make_multibody_diagram",
    "make_multibody_plant",
    "multibody_coordinates",
    "multibody_projection",
    "parse_plant",
    "sdf_inertial",
    "segment_end_offset",
    "to_sdf",
]
