"""Which robot a loop drives: ``RobotConfig`` names a preset, how many of its sections, the
segments per section and the joint placement, and builds the robot's ``PccModel`` once for the
builder that owns it (``teleop.AddOctArmSlave``, ``kmf.MakeKmfDiagram``)."""

from dataclasses import dataclass
from typing import Optional

import numpy as np

from continuum_drake.params import OCTARM, SectionParams
from continuum_drake.pcc.model import JOINT_PLACEMENTS, PccModel
from continuum_drake.validation import require_choice, require_fields, require_int

ROBOT_PRESETS: dict[str, tuple[SectionParams, ...]] = {"octarm": OCTARM}
"""The robots a configuration can name, base section first: "octarm", the 3-section extensible
OctArm of 2.2.9 and 4.2 (``params.OCTARM``)."""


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

    def sections(self) -> tuple[SectionParams, ...]:
        """The robot's sections, base first."""
        sections = ROBOT_PRESETS[self.preset]
        return sections if self.num_sections is None else sections[: self.num_sections]

    def model(self, gravity: np.ndarray | tuple, extensible: bool = True) -> PccModel:
        """The robot's ``PccModel`` under ``gravity`` [m/s^2] (3,), extensible or not."""
        return PccModel(
            self.sections(),
            self.segments_per_section,
            extensible=extensible,
            gravity=gravity,
            joint_placement=self.joint_placement,
        )


__all__ = ["ROBOT_PRESETS", "RobotConfig"]
