"""``TensionInputs``: a tendon-driven robot's tensions as the inputs the model-based controllers
of ``control`` command (docs/control.md)."""

import numpy as np
from scipy.optimize import nnls

from continuum_drake._scalar import values
from continuum_drake.control.actuator_inputs import section_projection
from continuum_drake.control_settings import MpcParams
from continuum_drake.tendons.controller import holding_tensions
from continuum_drake.tendons.routing import CONTROL_MODES, TendonGeometry


class TensionInputs:
    """A tendon-driven robot's actuators for the controllers of ``control``
    (``control.actuator_inputs.ActuatorInputs``): one tension per tendon
    [N] in [pretension, max_tension], tau = -J(q)^T t with capstan friction
    (``tendons.TendonGeometry``). Section i's own inputs are the tendons anchored at its end."""

    port = "tensions"
    correction_port = "tension_correction"
    float_only = True
    """The routing's force is a compiled (numba) kernel: the controllers that take these
    inputs do not convert to AutoDiffXd."""
    depends_on_state = True

    def __init__(self, geometry: TendonGeometry, pretension: float, max_tension: float) -> None:
        if not isinstance(geometry, TendonGeometry):
            raise ValueError(f"geometry must be a TendonGeometry, got {type(geometry).__name__}")
        if not 0.0 <= pretension < max_tension:
            raise ValueError(
                f"0 <= pretension < max_tension is needed, got {pretension!r} and {max_tension!r}"
            )
        self.model, self.geometry = geometry.model, geometry
        self._mode = CONTROL_MODES.index("tension")
        self.size = geometry.num_tendons
        self.lower, self.upper = float(pretension), float(max_tension)
        self.rest = np.full(self.size, float(pretension))
        self.section_inputs = [
            np.flatnonzero(geometry.tendon_section == i) for i in range(self.model.num_sections)
        ]

    def max_rate(self, params: MpcParams) -> float:
        """Largest change [N/s]."""
        return params.max_tension_rate

    def force(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The generalized force (nq) of tensions u at x."""
        return self.geometry.forces(x, u, self._mode)[0]

    def force_map(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """d force / d t (nq, tendons): forward differences (friction makes it depend on t)."""
        base = self.force(x, u)
        columns = []
        for j in range(self.size):
            shifted = u.copy()
            shifted[j] += 1e-6
            columns.append((self.force(x, shifted) - base) / 1e-6)
        return np.array(columns).T

    def holding(self, q: np.ndarray, statics: np.ndarray) -> np.ndarray:
        """The tensions whose frictionless force best balances ``statics`` (``holding_tensions``),
        in the box."""
        tensions, _ = holding_tensions(self.geometry, q, self.lower, statics)
        return np.clip(tensions, self.lower, self.upper)

    def correction(
        self, x: np.ndarray, u: np.ndarray, tau: np.ndarray, joints: np.ndarray, inputs: np.ndarray
    ) -> np.ndarray:
        """The tension change (tendons) [N], >= 0 and on ``inputs`` only (a tendon only pulls),
        whose force at (x, u) best gives ``tau`` on ``joints`` as section forces
        (``control.actuator_inputs.section_projection``; ``scipy.optimize.nnls``: with 3 or more
        tendons a section any moment is reached, by few tendons, a vertex solution). float
        only."""
        x, u = np.asarray(values(x), float), np.asarray(values(u), float)
        P = section_projection(self.model, joints)
        F = P @ self.force_map(x, u)[np.ix_(joints, inputs)]
        du = np.zeros(self.size)
        du[inputs], _ = nnls(F, P @ np.asarray(values(tau), float)[joints])
        return du


__all__ = ["TensionInputs"]
