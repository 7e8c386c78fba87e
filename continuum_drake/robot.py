"""Which robot a loop drives: ``RobotConfig`` names a preset, how many of its sections, the
segments per section and the joint placement, and builds the robot's ``PccModel`` once for the
builder that owns it (``teleop.AddOctArmSlave``, ``kmf.MakeKmfDiagram``)."""

from dataclasses import dataclass, field, fields
from typing import Optional

import numpy as np

from continuum_drake.params import OCTARM, TENDRIL, TENDRIL_3SECTION, SectionParams
from continuum_drake.pcc.model import JOINT_PLACEMENTS, PccModel
from continuum_drake.validation import require_choice, require_fields, require_instance, require_int

ROBOT_PRESETS: dict[str, tuple[SectionParams, ...]] = {
    "octarm": OCTARM,
    "tendril": TENDRIL.sections(),
    "tendril3": TENDRIL_3SECTION.sections(),
}
"""The robots a configuration can name, base section first: "octarm", the 3-section extensible
OctArm of 2.2.9 and 4.2 (``params.OCTARM``); "tendril" and "tendril3", the 2- and 3-section
Tendril (``params.TENDRIL``, ``params.TENDRIL_3SECTION``), tendon-driven (``tendons``)."""


@dataclass
class SectionConfig:
    """One section as a YAML configuration gives it: the fields of ``SectionParams`` (units
    there), defaults the OctArm's base section at a fixed length (``s_min``, ``s_max`` None: an
    omitted field keeps its default, so these two default to None); ``params()`` validates
    it."""

    mass: float = OCTARM[0].mass
    length: float = OCTARM[0].length
    radius: float = OCTARM[0].radius
    k_u: float = OCTARM[0].k_u
    k_v: float = OCTARM[0].k_v
    b_u: float = OCTARM[0].b_u
    b_v: float = OCTARM[0].b_v
    d: float = OCTARM[0].d
    s_min: Optional[float] = None
    s_max: Optional[float] = None
    k_s: float = OCTARM[0].k_s
    b_s: float = OCTARM[0].b_s
    name: str = OCTARM[0].name

    def __post_init__(self) -> None:
        require_fields(self)
        self.params()

    def params(self) -> SectionParams:
        """The ``SectionParams`` of these fields (``ValueError`` naming a bad one)."""
        return SectionParams(**{f.name: getattr(self, f.name) for f in fields(SectionParams)})

    @classmethod
    def of(cls, section: SectionParams) -> "SectionConfig":
        """The configuration of ``section``."""
        return cls(**{f.name: getattr(section, f.name) for f in fields(SectionParams)})


@dataclass
class RobotConfig:
    """The robot of a loop, as a YAML configuration can give it."""

    preset: str = "octarm"
    """One of ``ROBOT_PRESETS``."""
    num_sections: Optional[int] = None
    """The first ``num_sections`` sections of the preset, base first (None: all of them)."""
    segments_per_section: int = 2
    """Rigid segments of the PCC model per section (Ch. 3.2), >= 1."""
    joint_placement: str = "base"
    """"base" (the dissertation's) or "midpoint" (second order against rod theory)."""
    section_params: list[SectionConfig] = field(default_factory=list)
    """The robot's own sections, base first, in place of the preset's (empty: the preset's);
    ``continuum-drake identify`` writes them (docs/data.md)."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_choice("robot.preset", self.preset, tuple(ROBOT_PRESETS))
        available = len(ROBOT_PRESETS[self.preset])
        if self.num_sections is not None:
            require_int("robot.num_sections", self.num_sections, 1)
            if self.num_sections > available:
                raise ValueError(
                    f"robot.num_sections must be at most {available} (the {self.preset!r} preset's "
                    f"sections), got {self.num_sections}"
                )
        require_int("robot.segments_per_section", self.segments_per_section, 1)
        require_choice("robot.joint_placement", self.joint_placement, JOINT_PLACEMENTS)
        if not isinstance(self.section_params, (list, tuple)):
            raise ValueError(
                f"robot.section_params must be a list of SectionConfig, got "
                f"{self.section_params!r:.100}"
            )
        for k, section in enumerate(self.section_params):
            require_instance(f"robot.section_params[{k}]", section, SectionConfig)
        if self.section_params and self.num_sections is not None:
            raise ValueError("robot.num_sections must be None when robot.section_params are given")

    def sections(self) -> tuple[SectionParams, ...]:
        """The robot's sections, base first."""
        if self.section_params:
            return tuple(section.params() for section in self.section_params)
        sections = ROBOT_PRESETS[self.preset]
        return sections if self.num_sections is None else sections[: self.num_sections]

    def require_extensible(self, name: str = "robot") -> None:
        """``ValueError`` naming ``name`` unless every section is extensible (the pneumatic
        loops: slave controller, muscles, KMF's regulators)."""
        for i, section in enumerate(self.sections()):
            if not section.extensible:
                raise ValueError(
                    f"{name}: section {i} of preset {self.preset!r} is not extensible (no s_min, "
                    f"s_max): this loop drives the pneumatic OctArm; a tendon-driven robot is "
                    f"tendons.AddTendrilSlave's"
                )

    def model(self, gravity: np.ndarray | tuple, extensible: bool = True) -> PccModel:
        """The robot's ``PccModel`` under ``gravity`` [m/s^2] (3,), extensible or not."""
        return PccModel(
            self.sections(),
            self.segments_per_section,
            extensible=extensible,
            gravity=gravity,
            joint_placement=self.joint_placement,
        )


__all__ = ["ROBOT_PRESETS", "RobotConfig", "SectionConfig"]
