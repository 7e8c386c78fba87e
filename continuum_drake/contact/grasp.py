"""Whole-arm grasping with the OctArm's muscles: ``GraspParams``, ``grip_pressures`` (the
pressures that bend the gripping sections by a moment) and ``GraspController`` (a pressure ramp
from rest to the grip, then held), and ``curl_circle`` (where a section's curl is, to place what
it grasps). docs/contact.md."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from continuum_drake.control.actuator_inputs import MuscleInputs
from continuum_drake.pcc.model import PccModel
from continuum_drake.slave import MuscleParams, section_force_map
from continuum_drake.validation import require_fields, require_nonnegative, require_positive


@dataclass
class GraspParams:
    """How the OctArm grasps: the sections that curl round the object and their moment."""

    sections: list[int] = field(default_factory=lambda: [1, 2])
    """The gripping sections (0 is the proximal); the others stay at rest pressure."""
    moment: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """The bending moment about each gripping section's y axis (towards +x) [N m], per joint;
    the pressures saturate at the muscles' ``p_max``."""
    close_time: float = 2.0
    """The ramp from rest to the grip pressures [s] (smooth, zero rate at both ends)."""

    def __post_init__(self) -> None:
        require_fields(self)
        if not self.sections or len(self.sections) != len(self.moment):
            raise ValueError(
                f"sections and moment must be non-empty and of one length, got {self.sections} "
                f"and {self.moment}"
            )
        if len(set(self.sections)) != len(self.sections):
            raise ValueError(f"sections must not repeat, got {self.sections}")
        for k, section in enumerate(self.sections):
            if not (isinstance(section, int) and section >= 0):
                raise ValueError(f"sections[{k}] must be a section index >= 0, got {section!r}")
            require_nonnegative(f"moment[{k}]", self.moment[k])
        require_positive("close_time", self.close_time)


def grip_pressures(
    model: PccModel, params: GraspParams, muscles: MuscleParams = MuscleParams()
) -> np.ndarray:
    """The muscle pressures (3N) [Pa] of the grip: rest pressure on the sections that do not grip;
    on the gripping ones the least-squares pressures whose force is ``params.moment`` on every v
    joint (``MuscleInputs.correction``), clipped to [0, p_max]."""
    inputs = MuscleInputs(model, muscles)
    if max(params.sections) >= model.num_sections:
        raise ValueError(
            f"sections: the model has {model.num_sections} sections, got {params.sections}"
        )
    moments = np.zeros((model.num_sections, 3))  # (U, V, s) per section
    moments[params.sections, 1] = params.moment
    tau = section_force_map(model) @ moments.ravel()
    gripping = np.concatenate([inputs.section_inputs[i] for i in params.sections])
    change = inputs.correction(None, None, tau, np.arange(model.nq), gripping)
    return np.clip(inputs.rest + change, inputs.lower, inputs.upper)


class GraspController(LeafSystem):
    """The grasp's pressures: from rest to ``grip_pressures`` over ``params.close_time``.

    .. pydrake_system::

        name: GraspController
        output_ports:
        - pressures

    ``pressures`` (3N) [Pa] = p_rest + s(t / T) (p_grip - p_rest), s the smoothstep 3 r^2 - 2 r^3
    (r clipped to [0, 1]) and T ``close_time``. It reads no sensor: the soft arm conforms to the
    object, and the pressures set how hard it holds (what a McKibben arm's regulators accept)."""

    def __init__(
        self,
        model: PccModel,
        params: GraspParams = GraspParams(),
        muscles: MuscleParams = MuscleParams(),
    ) -> None:
        LeafSystem.__init__(self)
        self.params = params
        self.rest = MuscleInputs(model, muscles).rest
        self.grip = grip_pressures(model, params, muscles)
        self.DeclareVectorOutputPort("pressures", self.rest.size, self._calc)

    def _calc(self, context: Context, out: BasicVector) -> None:
        r = min(1.0, max(0.0, context.get_time() / self.params.close_time))
        out.SetFromVector(self.rest + (3 * r**2 - 2 * r**3) * (self.grip - self.rest))


def curl_circle(model: PccModel, q: np.ndarray, section: int) -> tuple[np.ndarray, float]:
    """The circle through ``section``'s joints and tip at ``q`` in its bending plane (base
    x-z; a section of equal joint angles has its chain's vertices on one circle): (centre (3)
    [m], radius [m]), from its first, middle and last vertices. ValueError for a straight
    section."""
    if not (isinstance(section, (int, np.integer)) and 0 <= section < model.num_sections):
        raise ValueError(f"section must be in [0, {model.num_sections}), got {section!r}")
    if model.segments_per_section < 2:
        raise ValueError("curl_circle needs at least 2 segments per section (3 vertices)")
    points = model.backbone_points(q)
    joints = np.flatnonzero(model.segment_section == section)
    a, b, c = points[joints[0]], points[(joints[0] + joints[-1] + 1) // 2], points[joints[-1] + 1]
    A = 2 * np.array([[b[0] - a[0], b[2] - a[2]], [c[0] - a[0], c[2] - a[2]]])
    rhs = np.array(
        [
            b[0] ** 2 - a[0] ** 2 + b[2] ** 2 - a[2] ** 2,
            c[0] ** 2 - a[0] ** 2 + c[2] ** 2 - a[2] ** 2,
        ]
    )
    if abs(np.linalg.det(A)) < 1e-12:
        raise ValueError(f"section {section} is straight at q: it has no curl")
    x, z = np.linalg.solve(A, rhs)
    return np.array([x, 0.0, z]), float(np.hypot(a[0] - x, a[2] - z))


__all__ = ["GraspController", "GraspParams", "curl_circle", "grip_pressures"]
