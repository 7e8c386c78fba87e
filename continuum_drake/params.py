"""Validated, frozen parameter sets for robots and devices, with the dissertation's presets.

Values quoted from the dissertation carry their source (table or section). Values it does
not give are chosen to be physically plausible and are marked "chosen".
"""

import math
from dataclasses import dataclass

from continuum_drake.validation import (
    LENGTH_RANGE,
    require_between,
    require_fields,
    require_int,
    require_vector,
)
from continuum_drake.validation import require as _require

HANGING = (0.0, 0.0, 9.81)
"""Gravity of the dissertation's Ch. 3 and 4.2 experiments: the robot hangs along its base's +z
[m/s^2] (a dropped mass falls along +z)."""

NO_GRAVITY = (0.0, 0.0, 0.0)
"""Gravity of the teleoperation slave, which lies on a frictionless table (2.2.9) [m/s^2]."""

HAPTIC_RATE = 2500.0
"""On-board refresh rate of the HaptOct's impedance loop (2.2.5) [Hz]."""

P_MAX = 0.55e6
"""Largest OctArm muscle pressure [Pa] (about 80 psi; chosen, plausible for the OctArm)."""

P_REST = P_MAX / 2.0
"""Pressure at which an OctArm muscle exerts no net force [Pa]: mid range (4.2.4.2)."""


@dataclass(frozen=True)
class SectionParams:
    """One continuum section.

    Stiffness and damping are per joint of the two-segment piece-wise model of Ch. 3
    (Table 3.1); ``continuum_drake.pcc`` documents how they scale with segment count.
    """

    mass: float
    """Section mass [kg], > 0."""
    length: float
    """Backbone arc length [m], > 0; for an extensible section the spring's rest length."""
    radius: float
    """Section (cylinder) radius [m], > 0, used for the inertia of eq. 3.9."""
    k_u: float
    """Bending stiffness of each u joint [N m/rad], >= 0."""
    k_v: float
    """Bending stiffness of each v joint [N m/rad], >= 0."""
    b_u: float
    """Bending damping of each u joint [N m s/rad], >= 0."""
    b_v: float
    """Bending damping of each v joint [N m s/rad], >= 0."""
    d: float
    """Actuator (tendon or muscle) offset from the backbone [m], > 0 (eq. 2.6-2.8)."""
    s_min: float | None = None
    """Shortest arc length [m] of an extensible section; None for a fixed-length one."""
    s_max: float | None = None
    """Longest arc length [m] of an extensible section; None for a fixed-length one."""
    k_s: float = 0.0
    """Axial stiffness [N/m] about ``length``, >= 0 (extensible sections)."""
    b_s: float = 0.0
    """Axial damping [N s/m], >= 0 (extensible sections)."""
    name: str = ""
    """Human-readable label, e.g. "proximal"."""

    def __post_init__(self):
        require_fields(self)
        positive = (lambda x: x > 0, "finite and > 0")
        nonnegative = (lambda x: x >= 0, "finite and >= 0")
        for attr, (cond, accepted) in {
            "mass": positive,
            "length": positive,
            "radius": (lambda x: LENGTH_RANGE[0] <= x <= LENGTH_RANGE[1], "in [1e-06, 1000] m"),
            "d": positive,
            "k_u": nonnegative,
            "k_v": nonnegative,
            "b_u": nonnegative,
            "b_v": nonnegative,
            "k_s": nonnegative,
            "b_s": nonnegative,
        }.items():
            _require(attr, getattr(self, attr), cond, accepted)
        if (self.s_min is None) != (self.s_max is None):
            raise ValueError("s_min and s_max must both be given (extensible) or both be None")
        if self.s_min is not None:
            _require(
                "s_min", self.s_min, lambda x: 0 < x <= self.length, f"in (0, length={self.length}]"
            )
            _require("s_max", self.s_max, lambda x: x >= self.length, f">= length={self.length}")

    @property
    def extensible(self) -> bool:
        """True when the section has an extension range."""
        return self.s_min is not None


# Table 3.1: the OctArm's middle ("proximal") and tip ("distal") sections in Ch. 3.
# d (muscle offset) is not given: chosen as 2/3 of the section radius.
OCTARM_CH3 = (
    SectionParams(
        mass=0.60,
        length=0.19,
        radius=0.045,
        k_u=2.4,
        k_v=2.4,
        b_u=0.6,
        b_v=0.6,
        d=0.030,
        name="proximal",
    ),
    SectionParams(
        mass=0.25,
        length=0.19,
        radius=0.03,
        k_u=1.13,
        k_v=1.13,
        b_u=0.15,
        b_v=0.15,
        d=0.020,
        name="distal",
    ),
)
"""The two sections of Table 3.1, proximal then distal."""


def _extensible(section, name, k_s, b_s, extension=0.30):
    """An extensible copy whose range [s_min, (1 + extension) s_min] is centred on length.

    Ch. 3.4 initialises each section halfway between its shortest and longest length, so
    Table 3.1's 0.19 m is taken as the mid-range length; 2.2.9.1 gives the ~30% extension.
    """
    s_min = section.length / (1.0 + extension / 2.0)
    return SectionParams(
        mass=section.mass,
        length=section.length,
        radius=section.radius,
        k_u=section.k_u,
        k_v=section.k_v,
        b_u=section.b_u,
        b_v=section.b_v,
        d=section.d,
        s_min=s_min,
        s_max=s_min * (1.0 + extension),
        k_s=k_s,
        b_s=b_s,
        name=name,
    )


# Three extensible sections for teleoperation (2.2.9) and KMF (4.2). The base section is not
# in Table 3.1: chosen heavier, wider and stiffer than the middle one. Axial stiffness and
# damping are chosen (the dissertation gives none) so that the muscles of
# ``continuum_drake.slave.MuscleParams`` span each section's extension range
# (k_s (s_max - s_min) / 2 = 3 x the muscle force at full pressure); hanging, the distal
# sections' weight then stretches the base section by about 2.5 mm.
OCTARM = (
    _extensible(
        SectionParams(
            mass=1.0, length=0.19, radius=0.055, k_u=4.0, k_v=4.0, b_u=1.0, b_v=1.0, d=0.037
        ),
        "base",
        k_s=7200.0,
        b_s=290.0,
    ),
    _extensible(OCTARM_CH3[0], "middle", k_s=4800.0, b_s=190.0),
    _extensible(OCTARM_CH3[1], "tip", k_s=3000.0, b_s=120.0),
)
"""The 3-section, 9 DoF extensible OctArm, base to tip."""


@dataclass(frozen=True)
class HaptOctParams:
    """The HaptOct master device (2.2.1-2.2.3)."""

    num_sections: int = 3
    """Continuum sections, each with three measurement cables (2.2.1)."""
    rest_length: float = 0.10
    """Section length at rest [m] (2.2.1)."""
    max_extension: float = 1.0
    """Extension beyond rest length the device allows, as a fraction (100%, 2.2.1)."""
    max_bend: float = math.pi
    """Largest bend angle theta per section [rad] (about 180 degrees, 2.2.1)."""
    cable_offset: float = 0.015
    """Cable radius d from the section's centre [m]; chosen (not given)."""
    encoder_counts_per_turn: int = 2000
    """HEDS-5540 counts per spool turn (2.2.3)."""
    spool_diameter: float = 0.0254
    """Cable spool diameter [m] (2.2.3)."""
    section_mass: float = 0.02
    """Moving mass per section [kg]; chosen (a light spring-and-spacer section)."""

    def __post_init__(self):
        require_fields(self)
        require_int("num_sections", self.num_sections, 1)
        _require("rest_length", self.rest_length, lambda x: x > 0, "finite and > 0")
        _require("max_extension", self.max_extension, lambda x: x >= 0, "finite and >= 0")
        _require("max_bend", self.max_bend, lambda x: 0 < x <= 2 * math.pi, "in (0, 2 pi]")
        _require("cable_offset", self.cable_offset, lambda x: x > 0, "finite and > 0")
        require_int("encoder_counts_per_turn", self.encoder_counts_per_turn, 1)
        _require("spool_diameter", self.spool_diameter, lambda x: x > 0, "finite and > 0")
        _require("section_mass", self.section_mass, lambda x: x > 0, "finite and > 0")

    @property
    def encoder_resolution(self) -> float:
        """Cable length per encoder count [m]: pi * spool_diameter / counts (39.9 um)."""
        return math.pi * self.spool_diameter / self.encoder_counts_per_turn

    @property
    def max_length(self) -> float:
        """Longest section length [m]: rest_length * (1 + max_extension)."""
        return self.rest_length * (1.0 + self.max_extension)


HAPTOCT = HaptOctParams()
"""The HaptOct as built (2.2)."""


MAX_TENDRIL_SEGMENTS = 1000
"""Most universal joints per Tendril section ``TendrilParams`` accepts (a bound on model size)."""


@dataclass(frozen=True)
class TendrilParams:
    """The Gazebo Tendril of 2.3.1 and 4.1.3: a chain of universal joints, each followed by a
    carbon-fibre backbone cylinder and a spacer disk (one "element").

    Radii, masses, the spacer thickness, the excerpt's inertias, joint limits and damping are
    the SDF excerpt's (2.3.1). Segment counts are chosen so the per-axis limit of 0.314 rad
    lets the proximal section bend +-90 degrees and the distal +-180 degrees (4.1.5) with the
    bend spread evenly over its joints. Section lengths are chosen (the dissertation does not
    give them): with 0.5 m each, three of the 15 planar states see the 4.1.5 goal, at three
    different sizes, as in the dissertation (``diagrams/search_study.py`` prints them).
    The rod length of a section is its element length less the spacer.
    """

    section_lengths: tuple = (0.5, 0.5)
    """Proximal and distal arc length [m] (chosen)."""
    segments_per_section: tuple = (5, 10)
    """Universal joints (elements) per section."""
    rod_radius: float = 0.002
    """Backbone cylinder radius [m] (SDF excerpt)."""
    rod_mass: float = 0.0005
    """Backbone cylinder mass [kg] per element (SDF excerpt)."""
    rod_inertia: tuple = (3.6e-4, 3.6e-4, 1.9e-5)
    """The excerpt's rod (ixx, iyy, izz) about its centre [kg m^2]: far above a solid 0.5 g
    cylinder's (Gazebo needs the padding to stay stable); ``inertia="geometric"`` in
    ``tendril.tendril_sdf`` uses the solid cylinder instead."""
    spacer_length: float = 0.003
    """Spacer disk thickness [m]."""
    spacer_radius: float = 0.008
    """Spacer disk radius [m]."""
    spacer_mass: float = 0.0054
    """Spacer disk mass [kg]."""
    spacer_inertia: tuple = (7.0e-4, 7.0e-4, 1.3e-3)
    """The excerpt's spacer (ixx, iyy, izz) [kg m^2]."""
    joint_limit: float = math.pi / 10
    """Universal-joint limit on each axis [rad], symmetric: the excerpt's 0.314, read as pi/10."""
    joint_damping: float = 0.002
    """Universal-joint damping on each axis [N m s/rad] (SDF excerpt)."""
    joint_stiffness: tuple = (0.05, 0.02)
    """Torsional spring on each joint axis, per section [N m/rad] (the ``jointSpring2``
    plugin, Fig. 2.13; chosen)."""

    def __post_init__(self):
        require_fields(self)
        require_vector(
            "section_lengths",
            self.section_lengths,
            condition=lambda x: x > 0,
            accepted="finite lengths > 0 [m]",
            min_size=1,
        )
        require_vector(
            "joint_stiffness",
            self.joint_stiffness,
            condition=lambda x: x >= 0,
            accepted="finite stiffnesses >= 0 [N m/rad]",
            min_size=1,
        )
        for i, n in enumerate(self.segments_per_section):
            require_int(f"segments_per_section[{i}]", n, 1, MAX_TENDRIL_SEGMENTS)
        sizes = {
            len(self.section_lengths),
            len(self.segments_per_section),
            len(self.joint_stiffness),
        }
        if len(sizes) != 1:
            raise ValueError(
                "section_lengths, segments_per_section and joint_stiffness must have "
                "one entry per section"
            )
        for attr in ("rod_inertia", "spacer_inertia"):
            require_vector(
                attr, getattr(self, attr), 3, lambda x: x > 0, "3 finite numbers > 0 [kg m^2]"
            )
        for attr in ("rod_mass", "spacer_length", "spacer_mass", "joint_limit"):
            _require(attr, getattr(self, attr), lambda x: x > 0, "finite and > 0")
        for attr in ("rod_radius", "spacer_radius"):
            require_between(attr, getattr(self, attr), *LENGTH_RANGE, "m")
        _require("joint_damping", self.joint_damping, lambda x: x >= 0, "finite and >= 0")
        for i, length in enumerate(self.section_lengths):
            _require(
                f"section_lengths[{i}]",
                length,
                lambda x, i=i: x / self.segments_per_section[i] > self.spacer_length,
                "longer than its spacers",
            )

    @property
    def num_sections(self) -> int:
        """Number of sections (entries of ``section_lengths``)."""
        return len(self.section_lengths)

    def element_length(self, section: int) -> float:
        """Length of one element (rod plus spacer) of ``section`` [m]."""
        return self.section_lengths[section] / self.segments_per_section[section]

    def rod_length(self, section: int) -> float:
        """Backbone cylinder length of ``section`` [m]."""
        return self.element_length(section) - self.spacer_length

    def sections(self) -> tuple[SectionParams, ...]:
        """The Tendril's sections for a ``PccModel`` (its dynamic plant, ``tendons.AddTendril``):
        each section's elements (rod and spacer) as its mass, the spacers' radius for its
        inertia, and its n joints' springs and dampers in series as one section's stiffness
        k / n and damping b / n (a ``PccModel`` section has k_u / 2: k_u = 2 k / n); the tendon
        offset d is 0.75 of the spacer radius (chosen). Not extensible: the carbon-fibre backbone
        keeps its length."""
        sections = []
        for i, n in enumerate(self.segments_per_section):
            k = 2.0 * self.joint_stiffness[i] / n
            b = 2.0 * self.joint_damping / n
            sections.append(
                SectionParams(
                    mass=n * (self.rod_mass + self.spacer_mass),
                    length=self.section_lengths[i],
                    radius=self.spacer_radius,
                    k_u=k,
                    k_v=k,
                    b_u=b,
                    b_v=b,
                    d=0.75 * self.spacer_radius,
                    name=f"tendril{i}",
                )
            )
        return tuple(sections)


TENDRIL = TendrilParams()
"""The two-section Tendril of the search study (4.1)."""

TENDRIL_3SECTION = TendrilParams(
    section_lengths=(0.4, 0.4, 0.4),
    segments_per_section=(4, 8, 8),
    joint_stiffness=(0.08, 0.04, 0.02),
    joint_damping=0.02,
)
"""A three-section Tendril (4.1.3: "2 or 3 sections"; lengths, element counts, springs and
dampers chosen; the damping ten times the excerpt's, which Gazebo paired with inertias padded a
hundredfold: with the rods' own inertias it left the arm swinging for tens of seconds): the
robot of the tendon-driven runs (``tendons.AddTendril``)."""
