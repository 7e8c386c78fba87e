"""The PCC robot's descriptions for other tools: URDF and MJCF (MuJoCo) files of the chain of
``continuum_drake.pcc.multibody_chain``, and the Jones visual model of 2.3.2.

``to_urdf(model)`` writes the same rigid-body system as ``to_sdf`` (no universal joints there:
each becomes revolute ``u{j}`` about x, a massless link, revolute ``v{j}`` about y), with a
``tip`` frame. ``to_mjcf(model)`` writes it for MuJoCo. ``to_jones_urdf(sections)`` writes the
Jones visual model (2.3.2): per section the virtual chain Rz(phi) Ry(theta/2) Tz(chord)
Ry(theta/2) Rz(-phi), whose joint values ``kinematics.jones_joint_positions`` and
``kinematics.allen_to_jones_joint_positions`` give. docs/multibody_urdf.md has the joint mapping
and how to view the models.
"""

import math
from collections.abc import Sequence
from typing import Any, Optional, Union

import numpy as np

from continuum_drake.kinematics import MAX_BEND
from continuum_drake.params import SectionParams
from continuum_drake.pcc.model import PccModel
from continuum_drake.pcc.multibody_chain import (
    chain_links,
    internal_plant,
    joint_spring_parameters,
    multibody_projection,
    segment_end_offset,
)
from continuum_drake.validation import (
    is_number,
    require_bool,
    require_int,
    require_positive,
    require_xml_name,
)

VELOCITY_LIMIT = 100.0
"""Joint speed limit written into URDF files [rad/s or m/s], whose ``<limit>`` must carry one:
chosen large, not a property of the robot (the SDF writes none; continuous plants do not enforce
it)."""

JONES_JOINTS = ("phi", "theta_base", "chord", "theta_tip", "minus_phi")
"""The joints of one section's Jones virtual chain, base to tip (URDF name ``sec{i}_{joint}``):
revolute z by phi, revolute y by theta/2, prismatic z by the chord, revolute y by theta/2,
revolute z by -phi (``kinematics.jones_joint_positions``)."""

JONES_DISK_THICKNESS = 0.1
"""Thickness of the end disk drawn at every section end of the Jones model, as a fraction of
the section radius (chosen; visual only)."""


# ---------------------------------------------------------------------------- URDF


MUJOCO_URDF_COMPILER = (
    '<mujoco><compiler boundmass="1e-9" boundinertia="1e-12" discardvisual="false" '
    'fusestatic="false"/></mujoco>'
)
"""The element ``to_urdf`` writes for MuJoCo's URDF loader, which refuses moving massless links
(the ``cross{j}`` and ``ext{j}`` between two joints): MuJoCo bounds their mass and inertia below
by 1e-9 kg and 1e-12 kg m^2 (nine orders of magnitude under the segments'), keeps the visuals and
does not fuse the fixed links (the ``tip`` frame stays a body). The PCC model has no self-contact:
in MuJoCo disable contact (``mjDSBL_CONTACT``) or exclude the segments' pairs, as ``to_mjcf``
and Drake's plant do, or the overlapping cylinders of bent neighbours push apart."""


def _f(x):
    return f"{x:.17g}"


def _urdf_inertial(mass, inertia, z):
    ixx, iyy, izz = inertia
    return (
        f'<inertial><origin xyz="0 0 {_f(z)}" rpy="0 0 0"/><mass value="{_f(mass)}"/>'
        f'<inertia ixx="{_f(ixx)}" iyy="{_f(iyy)}" izz="{_f(izz)}" ixy="0" ixz="0" iyz="0"/>'
        "</inertial>"
    )


def _urdf_joint(
    name,
    kind,
    parent,
    child,
    z=0.0,
    axis=None,
    lower=0.0,
    upper=0.0,
    damping=None,
    velocity_limit=VELOCITY_LIMIT,
):
    text = (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 {_f(z)}" rpy="0 0 0"/>'
    )
    if axis is not None:
        # Effort 0: no joint motor (tendons, muscles or JointSprings drive the model).
        text += (
            f'<axis xyz="{axis}"/><limit lower="{_f(lower)}" upper="{_f(upper)}" effort="0" '
            f'velocity="{_f(velocity_limit)}"/>'
        )
    if damping is not None:
        text += f'<dynamics damping="{_f(damping)}" friction="0"/>'
    return text + "</joint>"


def _urdf_cylinder(tag, length, radius, z, material=None):
    shade = f'<material name="{material}"/>' if material else ""
    return (
        f'<{tag}><origin xyz="0 0 {_f(z)}" rpy="0 0 0"/><geometry><cylinder radius="{_f(radius)}" '
        f'length="{_f(length)}"/></geometry>{shade}</{tag}>'
    )


def _urdf_materials():
    """The two section shades of ``to_sdf`` (alternating sections), as named URDF materials."""
    return [
        f'<material name="section_{k}"><color rgba="{shade} {shade} 0.8 1"/></material>'
        for k, shade in enumerate((0.25, 0.75))
    ]


def _check_velocity_limit(velocity_limit):
    if not is_number(velocity_limit) or not velocity_limit > 0:
        raise ValueError(
            "velocity_limit must be a finite number > 0 [rad/s or m/s], "
            f"got {velocity_limit!r:.100}"
        )
    return float(velocity_limit)


def to_urdf(
    model: PccModel,
    name: str = "pcc_robot",
    joint_damping: bool = True,
    velocity_limit: float = VELOCITY_LIMIT,
) -> str:
    """URDF text of a ``PccModel``'s chain: the rigid-body system of ``to_sdf`` without
    universal joints (URDF has none, 2.3.2).

    Segment j's universal joint ``uv{j}`` becomes revolute ``u{j}`` (about x, child the massless
    link ``cross{j}``) then revolute ``v{j}`` (about the new y), which is Drake's
    UniversalJoint R = RotX(q0) RotY(q1). An extensible segment adds, as in the SDF, the
    massless link ``ext{j}`` and prismatic ``s{j}`` along z, limits s_min/n - l0 .. s_max/n - l0
    [m]. Joint order, limits (revolute +-``JOINT_LIMIT`` [rad]), damping (b_u n/2 on both
    axes; ``JointSprings`` adds the rest, as for the SDF), links ``seg{j}`` (mass, eq. 3.9
    inertia about the centre of mass l0/2 along z, visual and collision cylinders) equal the
    SDF's, so ``multibody_projection(model)`` maps q onto the URDF plant's q too. The root link
    ``world`` (Drake's world body) carries the base; the massless link ``tip``, fixed to the last
    segment, has its frame at the backbone tip with z along the tangent (the end effector).
    URDF holds no gravity: set the plant's to ``model.gravity`` (as ``parse_plant`` does). The
    ``<mujoco>`` element (``MUJOCO_URDF_COMPILER``, which Drake and other URDF readers ignore)
    lets MuJoCo's URDF loader take the massless links.

    Args:
        model: a ``PccModel``.
        name: the robot's name (letters, digits, '_', '.', '-').
        joint_damping: False writes zero damping (for callers that apply it).
        velocity_limit: the ``<limit velocity>`` URDF requires [rad/s or m/s], > 0.
    Raises:
        ValueError naming the argument.
    """
    if not isinstance(model, PccModel):
        raise ValueError(f"model must be a PccModel, got {type(model).__name__} {model!r:.100}")
    require_xml_name("name", name)
    require_bool("joint_damping", joint_damping)
    velocity_limit = _check_velocity_limit(velocity_limit)
    parts = [
        f'<?xml version="1.0"?>\n<robot name="{name}">',
        MUJOCO_URDF_COMPILER,
        *_urdf_materials(),
        '<link name="world"/>',
    ]
    parent, parent_z = "world", 0.0
    for link in chain_links(model, joint_damping):
        child, z = (
            link["name"],
            link["z"] - parent_z,
        )  # the joint origin in the parent link's frame [m]
        body = f'<link name="{child}">'
        if link["inertial"] is not None:
            mass, inertia, com = link["inertial"]
            body += _urdf_inertial(mass, inertia, com)
        if link["cylinder"] is not None:
            length, centre, r, section = link["cylinder"]
            body += _urdf_cylinder(
                "visual", length, r, centre, f"section_{section % 2}"
            ) + _urdf_cylinder("collision", length, r, centre)
        kind, joint, lower, upper, damping = link["joint"]
        if kind == "universal":
            j = joint[2:]
            parts.append(f'<link name="cross{j}"/>')
            parts.append(
                _urdf_joint(
                    f"u{j}",
                    "revolute",
                    parent,
                    f"cross{j}",
                    z,
                    "1 0 0",
                    lower,
                    upper,
                    damping,
                    velocity_limit,
                )
            )
            parts.append(
                _urdf_joint(
                    f"v{j}",
                    "revolute",
                    f"cross{j}",
                    child,
                    0.0,
                    "0 1 0",
                    lower,
                    upper,
                    damping,
                    velocity_limit,
                )
            )
        elif kind == "prismatic":
            parts.append(
                _urdf_joint(
                    joint, "prismatic", parent, child, z, "0 0 1", lower, upper, 0.0, velocity_limit
                )
            )
        else:
            parts.append(_urdf_joint(joint, "fixed", parent, child, z))
        parts.append(body + "</link>")
        parent, parent_z = child, link["z"]
    parts.append('<link name="tip"/>')
    parts.append(_urdf_joint("tip_joint", "fixed", parent, "tip", segment_end_offset(model)[-1]))
    parts.append("</robot>\n")
    return "\n".join(parts)


def _jones_sections(sections):
    if isinstance(sections, PccModel):
        return sections.sections
    if isinstance(sections, (SectionParams, str, bytes, dict)) or not hasattr(sections, "__iter__"):
        raise ValueError(
            "sections must be a PccModel or a non-empty sequence of SectionParams, "
            f"got {sections!r:.100}"
        )
    sections = tuple(sections)
    if not sections or not all(isinstance(s, SectionParams) for s in sections):
        raise ValueError(
            "sections must be a PccModel or a non-empty sequence of SectionParams, "
            f"got {sections!r:.100}"
        )
    return sections


def jones_joint_names(num_sections: int) -> list[str]:
    """The URDF joint names of ``to_jones_urdf`` in order: ``sec{i}_{joint}`` for every
    section i (base to tip) and joint in ``JONES_JOINTS``; ``num_sections`` an integer >= 1."""
    require_int("num_sections", num_sections, 1)
    return [f"sec{i}_{joint}" for i in range(num_sections) for joint in JONES_JOINTS]


def jones_section_urdf(
    section: SectionParams,
    index: int = 0,
    parent: str = "world",
    velocity_limit: float = VELOCITY_LIMIT,
) -> str:
    """The URDF ``<link>`` and ``<joint>`` elements of one section's Jones virtual chain (2.3.2),
    attached to the link ``parent``; its end link is ``sec{index}_end``.

    Links ``sec{i}_bend_plane`` (x along the bending direction), ``sec{i}_chord_base`` (z along
    the chord), ``sec{i}_chord_end``, ``sec{i}_end_plane`` and ``sec{i}_end`` (the section-end
    frame of ``kinematics.allen_transform``: z along the backbone tangent) follow the joints of
    ``JONES_JOINTS``. Limits: phi and -phi +-pi, theta/2 +-``MAX_BEND``/2 [rad], chord
    0 .. s_max (``section.length`` when not extensible) [m]. The end link draws a disk of the
    section radius; the chain is massless (a visual model).
    """
    if not isinstance(section, SectionParams):
        raise ValueError(
            f"section must be a SectionParams, got {type(section).__name__} {section!r:.100}"
        )
    require_int("index", index, 0)
    require_xml_name("parent", parent)
    velocity_limit = _check_velocity_limit(velocity_limit)
    s_max = section.s_max if section.extensible else section.length
    p = f"sec{index}_"
    links = ["bend_plane", "chord_base", "chord_end", "end_plane", "end"]
    axes = ["0 0 1", "0 1 0", "0 0 1", "0 1 0", "0 0 1"]
    limits = [
        (-math.pi, math.pi),
        (-MAX_BEND / 2, MAX_BEND / 2),
        (0.0, s_max),
        (-MAX_BEND / 2, MAX_BEND / 2),
        (-math.pi, math.pi),
    ]
    thickness = JONES_DISK_THICKNESS * section.radius
    parts = []
    for link, joint, axis, (lower, upper) in zip(links, JONES_JOINTS, axes, limits):
        disk = (
            _urdf_cylinder(
                "visual", thickness, section.radius, -thickness / 2, f"section_{index % 2}"
            )
            if link == "end"
            else ""
        )
        parts.append(f'<link name="{p}{link}">{disk}</link>')
        kind = "prismatic" if joint == "chord" else "revolute"
        parts.append(
            _urdf_joint(
                p + joint, kind, parent, p + link, 0.0, axis, lower, upper, None, velocity_limit
            )
        )
        parent = p + link
    return "\n".join(parts)


def to_jones_urdf(
    sections: Union[PccModel, Sequence[SectionParams]],
    name: str = "jones_robot",
    velocity_limit: float = VELOCITY_LIMIT,
) -> str:
    """URDF text of the Jones visual model (2.3.2) of a multi-section robot.

    Each section is the virtual chain of ``jones_section_urdf`` on the previous section's end
    (the first on the root link ``world``); the massless link ``tip`` is fixed at the last
    section's end. Set the joints (``jones_joint_names``) from Jones (s, kappa, phi) with
    ``kinematics.jones_joint_positions`` or from the Allen (u, v, s) of a physics model with
    ``kinematics.allen_to_jones_joint_positions``, section by section.

    Args:
        sections: a ``PccModel`` or a non-empty sequence of ``SectionParams``, base to tip.
        name: the robot's name (letters, digits, '_', '.', '-').
        velocity_limit: the ``<limit velocity>`` URDF requires [rad/s or m/s], > 0.
    """
    sections = _jones_sections(sections)
    require_xml_name("name", name)
    velocity_limit = _check_velocity_limit(velocity_limit)
    parts = [
        f'<?xml version="1.0"?>\n<robot name="{name}">',
        *_urdf_materials(),
        '<link name="world"/>',
    ]
    parent = "world"
    for i, section in enumerate(sections):
        parts.append(jones_section_urdf(section, i, parent, velocity_limit))
        parent = f"sec{i}_end"
    parts.append('<link name="tip"/>')
    parts.append(_urdf_joint("tip_joint", "fixed", parent, "tip"))
    parts.append("</robot>\n")
    return "\n".join(parts)


def _mjcf_bodies(model):
    """The MJCF bodies of ``model``: (link, joints) per massive link of ``chain_links``, each
    joint (kind, name, axis, stiffness, damping) in coordinate order (the SDF plant's)."""
    k, extra_b, _ = joint_spring_parameters(model)
    bodies, joints, coordinate = [], [], 0
    for link in chain_links(model):
        kind, joint, _, _, damping = link["joint"]
        if kind == "universal":
            j = joint[2:]
            joints += [("hinge", f"u{j}", "1 0 0", damping), ("hinge", f"v{j}", "0 1 0", damping)]
        elif kind == "prismatic":
            joints.append(("slide", joint, "0 0 1", damping))
        if link["inertial"] is None:
            # A massless link: its joints go into the next body (MuJoCo applies them in order).
            continue
        placed = []
        for kind, joint, axis, damping in joints:
            placed.append((kind, joint, axis, k[coordinate], damping + extra_b[coordinate]))
            coordinate += 1
        bodies.append((link, placed))
        joints = []
    return bodies


RK4_STABILITY_RADIUS = 2.6
"""|h lambda| below which RK4 is stable in every direction of the left half plane (its region
reaches 2.79 on the negative real axis and 2.83 on the imaginary one)."""


def stable_timestep(model: PccModel, cap: float = 0.0005, safety: float = 1.25) -> float:
    """The RK4 step [s] ``to_mjcf`` writes by default: ``cap`` (0.5 ms), or less where the
    model's fastest mode needs it, RK4_STABILITY_RADIUS / (``safety`` |lambda_max|), lambda the
    eigenvalues of the model linearised at rest (mass matrix, joint springs and dampers and the
    gravity's stiffness, in the MJCF's coordinates). Finer chains have faster modes: the
    dissertation's 0.5 ms diverges from 3 segments per section."""
    require_positive("cap", cap)
    require_positive("safety", safety)
    plant = internal_plant(model)
    context = plant.CreateDefaultContext()
    P, p0 = multibody_projection(model)
    rest = P @ model.rest_q + p0
    plant.SetPositions(context, rest)
    M = plant.CalcMassMatrix(context)
    joints = [joint for _, placed in _mjcf_bodies(model) for joint in placed]
    K = np.diag([joint[3] for joint in joints])
    D = np.diag([joint[4] for joint in joints])
    n, h = rest.size, 1e-6
    for i in range(n):  # gravity's stiffness: -dG/dq by central differences
        for sign in (1.0, -1.0):
            q = rest.copy()
            q[i] += sign * h
            plant.SetPositions(context, q)
            K[:, i] -= sign * plant.CalcGravityGeneralizedForces(context) / (2 * h)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ D]])
    fastest = float(np.abs(np.linalg.eigvals(A)).max())
    return min(float(cap), RK4_STABILITY_RADIUS / (safety * fastest)) if fastest > 0 else float(cap)


def to_mjcf(
    model: PccModel,
    name: str = "pcc_robot",
    timestep: Optional[float] = None,
    tendons: Optional[Any] = None,
) -> str:
    """MJCF (MuJoCo) text of the same rigid-body system as ``to_sdf(model)``.

    Body ``seg{j}`` per segment, its frame at the segment's base; joints in that body, applied
    in order: hinge ``u{j}`` about x, hinge ``v{j}`` about y (Drake's universal joint RotX RotY)
    and, extensible, slide ``s{j}`` along z (the segment's extension l_j - l0_j, as the SDF's
    prismatic joint). Joint springs and dampers are MuJoCo's joint ``stiffness`` (rest 0) and
    ``damping``: k n/2 and b n/2 on u and v, n k_s and n b_s on each slide (what the SDF plant's
    joint damping and ``JointSprings`` apply), no armature, no limits, explicit inertias equal to
    the SDF's, gravity ``model.gravity``, contacts disabled, RK4 at ``timestep`` [s] (default
    ``stable_timestep(model)``: 0.5 ms, or less for a model whose fastest mode needs it, so that
    every model runs as written). MuJoCo's coordinates are the SDF plant's:
    ``multibody_projection`` maps the model's q onto them.
    """
    if not isinstance(model, PccModel):
        raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
    require_xml_name("name", name)
    if timestep is None:
        timestep = stable_timestep(model)
    if not is_number(timestep) or not timestep > 0:
        raise ValueError(f"timestep must be a finite number > 0 [s], got {timestep!r:.100}")
    g = model.gravity
    parts = [
        f'<mujoco model="{name}">',
        '<compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'<option gravity="{_f(g[0])} {_f(g[1])} {_f(g[2])}" integrator="RK4" '
        f'timestep="{_f(timestep)}">'
        '<flag contact="disable"/></option>',
        "<worldbody>",
    ]

    def holes(disk, z):
        if tendons is None:
            return
        for t in np.flatnonzero(tendons.tendon_end >= disk):
            x, y = tendons.hole_local[t]
            parts.append(f'<site name="hole{disk}_{t}" pos="{_f(x)} {_f(y)} {_f(z)}"/>')

    holes(0, 0.0)
    parent_z, depth = 0.0, 0
    ends = segment_end_offset(model)
    for link, placed in _mjcf_bodies(model):
        parts.append(f'<body name="{link["name"]}" pos="0 0 {_f(link["z"] - parent_z)}">')
        depth += 1
        if link["name"].startswith("seg"):
            j = int(link["name"][3:])
            holes(j + 1, ends[j])
        for kind, joint, axis, stiffness, damping in placed:
            parts.append(
                f'<joint name="{joint}" type="{kind}" axis="{axis}" '
                f'stiffness="{_f(stiffness)}" '
                f'springref="0" damping="{_f(damping)}" armature="0"/>'
            )
        mass, (ixx, iyy, izz), com = link["inertial"]
        parts.append(
            f'<inertial pos="0 0 {_f(com)}" mass="{_f(mass)}" '
            f'diaginertia="{_f(ixx)} {_f(iyy)} {_f(izz)}"/>'
        )
        length, centre, r, _ = link["cylinder"]
        parts.append(
            f'<geom type="cylinder" fromto="0 0 {_f(centre - length / 2)} '
            f'0 0 {_f(centre + length / 2)}" '
            f'size="{_f(r)}" contype="0" conaffinity="0"/>'
        )
        parent_z = link["z"]
    parts.append(f'<site name="tip" pos="0 0 {_f(segment_end_offset(model)[-1])}"/>')
    parts.extend(["</body>"] * depth)
    parts.append("</worldbody>")
    if tendons is not None:
        parts.append("<tendon>")
        for t in range(tendons.num_tendons):
            sites = "".join(f'<site site="hole{d}_{t}"/>' for d in range(tendons.tendon_end[t] + 1))
            parts.append(f'<spatial name="tendon{t}">{sites}</spatial>')
        parts.append("</tendon><actuator>")
        for t in range(tendons.num_tendons):
            parts.append(f'<motor name="tension{t}" tendon="tendon{t}" gear="-1"/>')
        parts.append("</actuator>")
    parts.extend(["</mujoco>", ""])
    return "\n".join(parts)


__all__ = [
    "MUJOCO_URDF_COMPILER",
    "to_urdf",
    "to_mjcf",
    "stable_timestep",
    "RK4_STABILITY_RADIUS",
    "to_jones_urdf",
    "jones_section_urdf",
    "jones_joint_names",
    "JONES_JOINTS",
    "JONES_DISK_THICKNESS",
    "VELOCITY_LIMIT",
]
