"""The shapes ``diagrams/kinematics_demo.py`` draws: constant-curvature configurations of the
3-section OctArm (``params.OCTARM``), each section given by its total bend angle, bending plane
and extension (``KinematicsShapes``, ``allen_configurations``)."""

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from continuum_drake.kinematics import jones_to_allen
from continuum_drake.params import OCTARM, SectionParams
from continuum_drake.validation import require, require_fields, require_instance


@dataclass
class SectionShape:
    """One section: total bend angle theta = s kappa ``bend_deg`` [deg] in the plane at
    ``plane_deg`` [deg] (phi of Table 2.1), and ``extension`` in [-1, 1]: -1 shortest (s_min),
    0 rest length, 1 longest (s_max)."""

    bend_deg: float = 0.0
    plane_deg: float = 0.0
    extension: float = 0.0

    def __post_init__(self):
        require_fields(self)
        require("bend_deg", self.bend_deg)
        require("plane_deg", self.plane_deg)
        require("extension", self.extension, lambda x: -1.0 <= x <= 1.0, "in [-1, 1]")

    def allen(self, section: SectionParams) -> tuple[float, float, float]:
        """(u, v, s) of this shape on ``section`` (a ``params.SectionParams``)."""
        s = section.length
        if self.extension and section.s_max is None:
            raise ValueError(
                f"extension must be 0 on a fixed-length section, got {self.extension!r}"
            )
        if self.extension > 0:
            s = section.length + self.extension * (section.s_max - section.length)
        elif self.extension < 0:
            s = section.length + self.extension * (section.length - section.s_min)
        return jones_to_allen(s, math.radians(self.bend_deg) / s, math.radians(self.plane_deg))


@dataclass
class NamedShape:
    """A drawn shape: its ``name`` and one ``SectionShape`` per OctArm section, base first."""

    name: str = "straight"
    sections: list[SectionShape] = field(default_factory=lambda: [SectionShape() for _ in OCTARM])

    def __post_init__(self):
        require_fields(self)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"shape name must be a non-empty string, got {self.name!r}")
        if len(self.sections) != len(OCTARM):
            raise ValueError(
                f"shape {self.name!r}: sections must list {len(OCTARM)} sections (the OctArm's), "
                f"got {len(self.sections)}"
            )
        for section in self.sections:
            require_instance(f"shape {self.name!r} sections[...]", section, SectionShape)


def default_shapes() -> list[NamedShape]:
    """Straight, a C bend (60 deg per section), an S bend and a spatial twist at full extension."""
    return [
        NamedShape("straight"),
        NamedShape("C bend", [SectionShape(60.0) for _ in OCTARM]),
        NamedShape("S bend", [SectionShape(45.0), SectionShape(90.0, 180.0), SectionShape(45.0)]),
        NamedShape(
            "spatial, extended", [SectionShape(45.0, plane, 1.0) for plane in (0.0, 120.0, 240.0)]
        ),
    ]


@dataclass
class KinematicsShapes:
    """The settings of ``diagrams/kinematics_demo.py``: the shapes to draw, in order."""

    shapes: list[NamedShape] = field(default_factory=default_shapes)
    quick: bool = False
    """Marks the run quick (the demo is short either way)."""

    def __post_init__(self):
        require_fields(self)
        if len(self.shapes) == 0:
            raise ValueError("shapes must list at least one shape")
        for shape in self.shapes:
            require_instance("shapes[...]", shape, NamedShape)
        names = [shape.name for shape in self.shapes]
        if len(set(names)) != len(names):
            raise ValueError(f"shape names must be unique, got {names}")

    @classmethod
    def quick_study(cls) -> "KinematicsShapes":
        return cls(quick=True)


def allen_configurations(settings: Optional[KinematicsShapes] = None) -> dict[str, np.ndarray]:
    """{name: (N, 3) Allen configurations (u, v, s) of the OctArm's sections} of ``settings``
    (a ``KinematicsShapes``, default the four demo shapes)."""
    settings = KinematicsShapes() if settings is None else settings
    return {
        shape.name: np.array([part.allen(section) for part, section in zip(shape.sections, OCTARM)])
        for shape in settings.shapes
    }


__all__ = [
    "SectionShape",
    "NamedShape",
    "default_shapes",
    "KinematicsShapes",
    "allen_configurations",
]
