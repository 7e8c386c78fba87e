"""The PCC robot in Drake's multibody world: SDFormat model (2.3.1) and joint springs.

``to_sdf(model)`` writes the chain in the style of the dissertation's Gazebo model: one
universal joint per segment (axis 1 = x for u, axis 2 = y for v, with limits and damping),
and cylinder links with visual, collision and inertia. An extensible section adds, per
segment, a massless link after the universal joint and a prismatic joint along z; its
displacement is the segment's extension l_j - l0_j, so q_mbp = B q + b0 - l0 (see
``multibody_projection``).

Drake's parser ignores ``<spring_stiffness>`` on universal joints and takes one damping
value for both axes, so ``JointSprings`` (the ``jointSpring2`` plugin, Fig. 2.13) applies
-K (q - q_rest) on every axis (and the damping difference when b_v != b_u) through the
plant's applied generalized force input.
"""

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, values
from continuum_drake.errors import system_error

JOINT_LIMIT = np.pi
"""Universal-joint limit written into the SDF [rad] (continuous plants do not enforce it)."""


def _inertial(mass, ixx, iyy, izz, z):
    return (f"<inertial><pose>0 0 {z:.17g} 0 0 0</pose><mass>{mass:.17g}</mass><inertia>"
            f"<ixx>{ixx:.17g}</ixx><iyy>{iyy:.17g}</iyy><izz>{izz:.17g}</izz>"
            "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>")


def _axis(tag, xyz, damping, lower=-JOINT_LIMIT, upper=JOINT_LIMIT):
    return (f"<{tag}><xyz>{xyz}</xyz><limit><lower>{lower:.17g}</lower><upper>{upper:.17g}</upper>"
            f"<effort>0</effort></limit><dynamics><damping>{damping:.17g}</damping>"
            f"</dynamics></{tag}>")


def to_sdf(model, name="pcc_robot", joint_damping=True):
    """SDFormat 1.9 text of a ``PccModel``'s chain (fixed to the world at the base).

    Link ``seg{j}``'s frame is at segment j's base in the straight rest configuration;
    its centre of mass is l0/2 along z (eq. 3.9 inertia about it). With
    ``joint_damping=False`` the joints carry no damping (for callers that apply it).
    """
    parts = [f'<?xml version="1.0"?>\n<sdf version="1.9">\n<model name="{name}">']
    z = 0.0
    parent = "world"
    for j in range(model.num_segments):
        sec = model.sections[model.segment_section[j]]
        l0 = model.segment_rest_length[j]
        r = model.segment_radius[j]
        ixx, iyy, izz = model.segment_inertia[j]
        n = model.segments_per_section
        b_u = sec.b_u * n / 2.0 if joint_damping else 0.0
        universal_child = f"ext{j}" if model.extensible else f"seg{j}"
        if model.extensible:
            parts.append(f'<link name="ext{j}"><pose>0 0 {z:.17g} 0 0 0</pose>'
                         + _inertial(0.0, 0.0, 0.0, 0.0, 0.0) + "</link>")
        geometry = f"<geometry><cylinder><length>{l0:.17g}</length><radius>{r:.17g}</radius></cylinder></geometry>"
        shade = 0.25 + 0.5 * (model.segment_section[j] % 2)
        parts.append(
            f'<link name="seg{j}"><pose>0 0 {z:.17g} 0 0 0</pose>'
            + _inertial(model.segment_mass[j], ixx, iyy, izz, l0 / 2.0)
            + f'<visual name="visual"><pose>0 0 {l0 / 2:.17g} 0 0 0</pose>{geometry}'
            f"<material><diffuse>{shade} {shade} 0.8 1</diffuse></material></visual>"
            f'<collision name="collision"><pose>0 0 {l0 / 2:.17g} 0 0 0</pose>{geometry}</collision>'
            "</link>")
        # Damping: Drake uses one value for both universal axes; JointSprings adds b_v - b_u.
        parts.append(
            f'<joint name="uv{j}" type="universal"><parent>{parent}</parent><child>{universal_child}</child>'
            + _axis("axis", "1 0 0", b_u) + _axis("axis2", "0 1 0", b_u) + "</joint>")
        if model.extensible:
            s_min, s_max = sec.s_min / n, sec.s_max / n
            parts.append(
                f'<joint name="s{j}" type="prismatic"><parent>ext{j}</parent><child>seg{j}</child>'
                + _axis("axis", "0 0 1", 0.0, s_min - l0, s_max - l0) + "</joint>")
        parent = f"seg{j}"
        z += l0
    parts.append("</model>\n</sdf>\n")
    return "\n".join(parts)


def multibody_projection(model):
    """(P, p0) with q_mbp = P q + p0 and qd_mbp = P qd for the plant parsed from ``to_sdf``.

    Non-extensible: q_mbp = q. Extensible: per segment (u, v, l - l0), l = s / n.
    """
    if not model.extensible:
        return np.eye(model.nq), np.zeros(model.nq)
    rows = []
    offsets = []
    for j in range(model.num_segments):
        rows.extend([model.B[3 * j], model.B[3 * j + 1], model.B[3 * j + 2]])
        offsets.extend([0.0, 0.0, -model.segment_rest_length[j]])
    return np.array(rows), np.array(offsets)


def _full_stiffness_damping(model):
    """Per-MBP-coordinate stiffness, extra damping (beyond the SDF's) and rest positions."""
    P, p0 = multibody_projection(model)
    n = model.segments_per_section
    k, extra_b, rest = [], [], []
    for j in range(model.num_segments):
        sec = model.sections[model.segment_section[j]]
        k.extend([sec.k_u * n / 2.0, sec.k_v * n / 2.0])
        extra_b.extend([0.0, (sec.b_v - sec.b_u) * n / 2.0])
        rest.extend([0.0, 0.0])
        if model.extensible:
            # The section's axial spring k_s (s - L) acts on s = sum of segment lengths:
            # n springs in series of n k_s each give k_s on the sum.
            k.append(sec.k_s * n)
            extra_b.append(sec.b_s * n)
            rest.append(0.0)
    return np.array(k), np.array(extra_b), np.array(rest)


@TemplateSystem.define("JointSprings_", T_list=SYSTEM_SCALARS)
def JointSprings_(T):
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
            for name, x in (("stiffness", self.stiffness), ("damping", self.damping), ("rest", self.rest)):
                if x.shape != (n,) or not np.all(np.isfinite(x)):
                    raise ValueError(f"{name} must be a finite vector of length {n}")
            self.DeclareVectorInputPort("state", 2 * n)
            self.DeclareVectorOutputPort("generalized_force", n, self._calc)

        def _calc(self, context, output):
            x = self.get_input_port(0).Eval(context)
            if not all_finite(x):
                raise system_error(self, "input port 'state' is not finite", context, str(values(x)))
            n = self.stiffness.size
            output.SetFromVector(-self.stiffness * (x[:n] - self.rest) - self.damping * x[n:])

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, **other._copy_arguments, converter=converter)

    return Impl


JointSprings = JointSprings_[None]


def parse_plant(model, plant, joint_damping=True):
    """Parse ``to_sdf(model)`` into an unfinalized plant, set gravity, and finalize it."""
    Parser(plant).AddModelsFromString(to_sdf(model, joint_damping=joint_damping), "sdf")
    plant.mutable_gravity_field().set_gravity_vector(model.gravity)
    plant.Finalize()
    return plant


def _add_plant_and_springs(model, builder, time_step):
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step)
    parse_plant(model, plant)
    k, extra_b, rest = _full_stiffness_damping(model)
    springs = builder.AddSystem(JointSprings(k, extra_b, rest))
    springs.set_name("joint_springs")
    builder.Connect(plant.get_state_output_port(), springs.get_input_port(0))
    return plant, springs


def make_multibody_plant(model, builder, time_step=0.0):
    """Add the robot as a MultibodyPlant (with SceneGraph), gravity and JointSprings.

    The springs (system "joint_springs") drive the plant's applied generalized force
    input. Returns the plant. For an extra generalized-force input use
    ``make_multibody_diagram``.
    """
    plant, _ = _add_plant_and_springs(model, builder, time_step)
    builder.Connect(builder.GetSubsystemByName("joint_springs").get_output_port(0),
                    plant.get_applied_generalized_force_input_port())
    return plant


def make_multibody_diagram(model, time_step=0.0):
    """A Diagram of the robot in MultibodyPlant with springs and an exported ``tau`` input.

    ``tau`` (size plant.num_velocities()) is added to the springs' force and applied as
    generalized force. Returns (diagram, plant).
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder

    builder = DiagramBuilder()
    plant, springs = _add_plant_and_springs(model, builder, time_step)
    adder = builder.AddSystem(Adder(2, plant.num_velocities()))
    builder.Connect(springs.get_output_port(0), adder.get_input_port(0))
    builder.Connect(adder.get_output_port(0), plant.get_applied_generalized_force_input_port())
    builder.ExportInput(adder.get_input_port(1), "tau")
    builder.ExportOutput(plant.get_state_output_port(), "state")
    return builder.Build(), plant


def internal_plant(model):
    """A finalized MultibodyPlant<double> of the model without SceneGraph or joint damping,
    for algebra (the caller applies springs and dampers)."""
    return parse_plant(model, MultibodyPlant(0.0), joint_damping=False)


__all__ = ["to_sdf", "JointSprings", "make_multibody_plant", "make_multibody_diagram",
           "multibody_projection", "internal_plant"]
