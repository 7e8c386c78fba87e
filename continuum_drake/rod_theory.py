"""Continuum mechanics the PCC plant is measured against, and section parameters from material
data.

``elastica_cantilever`` solves the exact large-deflection (Kirchhoff, inextensible, unshearable,
torsion-free) rod clamped at the origin along +z under a uniform load per length and a tip force,
in three dimensions, as a boundary-value problem with ``scipy.integrate.solve_bvp``.
``cantilever_frequencies`` gives Euler-Bernoulli's bending frequencies of a clamped-free beam.
``pcc_static_shape`` finds the PCC model's static equilibrium under the same loads, so the two
can be compared (``diagrams/rod_theory.py``, docs/rod_theory.md).

``bending_stiffness(EI, length)`` is the k of ``SectionParams`` (per joint of the two-segment
model, Table 3.1) that makes a section's chain of joints as stiff as a rod of bending stiffness
EI: a segment of length l0 = L / n bent by theta stores EI theta^2 / (2 l0), so each of its
joints needs EI n / L = (k n / 2) with k = 2 EI / L, whatever n. ``rod_section`` builds a whole
``SectionParams`` from a solid circular rod's material.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional, Union

import numpy as np
import scipy.integrate
import scipy.optimize

from continuum_drake.params import SectionParams
from continuum_drake.validation import require, require_between, require_int, require_vector

if TYPE_CHECKING:
    from continuum_drake.pcc.model import PccModel

EULER_BERNOULLI_ROOTS = (1.8751040687119611, 4.6940911329741745, 7.8547574382376126)
"""beta_k L of a clamped-free Euler-Bernoulli beam's first three bending modes: the roots of
1 + cos(x) cosh(x) = 0."""


MAGNITUDE = (1e-12, 1e13)
"""Range of every positive physical argument here (lengths, radii, moduli, densities, EI, mass
per length, in SI units): beyond it the closed forms overflow or divide by zero."""

MAX_LOAD = 1e9
"""Largest tip force [N] or distributed force [N/m] component accepted."""

MAX_STEPS = 10_000
"""Most load increments (``steps``) a solve takes."""

MAX_NODES = 100_000
"""Most mesh nodes of the elastica (solve_bvp's own limit)."""


def _positive(name, value, unit):
    return require_between(name, value, *MAGNITUDE, unit)


def _load(name, value, unit):
    vector = require_vector(name, value, 3, accepted=f"a finite 3-vector [{unit}]")
    if np.abs(vector).max() > MAX_LOAD:
        raise ValueError(
            f"{name} must have components of magnitude at most {MAX_LOAD:g} [{unit}], got "
            f"{vector.tolist()}"
        )
    return vector


def bending_stiffness(EI: float, length: float) -> float:
    """``SectionParams.k_u`` / ``k_v`` [N m/rad] of a section of ``length`` [m] that bends like a
    rod of bending stiffness ``EI`` [N m^2]: 2 EI / L (the model gives each of its n joints
    k n / 2 = EI / l0)."""
    return 2.0 * _positive("EI", EI, "N m^2") / _positive("length", length, "m")


def rod_section(
    length: float,
    radius: float,
    youngs_modulus: float,
    density: float,
    damping: float = 0.0,
    tendon_offset: Optional[float] = None,
) -> SectionParams:
    """``SectionParams`` of a solid circular rod: mass rho pi r^2 L [kg], bending stiffness
    ``bending_stiffness(E pi r^4 / 4, L)`` about both axes, joint damping ``damping`` [N m s/rad]
    (per joint of the two-segment model, as Table 3.1's b), tendons at ``tendon_offset`` [m]
    from the backbone (default the radius).

    Args: ``length`` [m], ``radius`` [m], ``youngs_modulus`` E [Pa], ``density`` rho [kg/m^3].
    """
    length = _positive("length", length, "m")
    radius = _positive("radius", radius, "m")
    E = _positive("youngs_modulus", youngs_modulus, "Pa")
    rho = _positive("density", density, "kg/m^3")
    damping = require_between("damping", damping, 0.0, MAGNITUDE[1], "N m s/rad")
    d = radius if tendon_offset is None else _positive("tendon_offset", tendon_offset, "m")
    k = bending_stiffness(E * math.pi * radius**4 / 4.0, length)
    return SectionParams(
        mass=rho * math.pi * radius**2 * length,
        length=length,
        radius=radius,
        k_u=k,
        k_v=k,
        b_u=damping,
        b_v=damping,
        d=d,
    )


def cantilever_frequencies(
    EI: float, mass_per_length: float, length: float, modes: int = 3
) -> np.ndarray:
    """The first ``modes`` (<= 3) bending frequencies [rad/s] of a clamped-free Euler-Bernoulli
    beam: (beta_k L)^2 sqrt(EI / (mu L^4))."""
    EI = _positive("EI", EI, "N m^2")
    mu = _positive("mass_per_length", mass_per_length, "kg/m")
    length = _positive("length", length, "m")
    if modes not in (1, 2, 3):
        raise ValueError(f"modes must be 1, 2 or 3, got {modes!r:.100}")
    return np.array(
        [x**2 * math.sqrt(EI / (mu * length**4)) for x in EULER_BERNOULLI_ROOTS[:modes]]
    )


@dataclass(frozen=True)
class ElasticaSolution:
    """The rod's equilibrium at ``s`` (arc length, m): positions ``r`` (N, 3) [m], unit tangents
    ``t``, internal force ``n`` [N] and moment ``m`` [N m] (what the part beyond s exerts on the
    part before it); ``tip`` = r at s = L. ``max_residual``: solve_bvp's largest relative
    residual."""

    s: np.ndarray
    r: np.ndarray
    t: np.ndarray
    n: np.ndarray
    m: np.ndarray
    max_residual: float

    @property
    def tip(self) -> np.ndarray:
        """The tip position r(L) [m] (3,)."""
        return self.r[-1]

    def position(self, s: Union[float, np.ndarray, Sequence[float]]) -> np.ndarray:
        """Positions [m] at arc lengths ``s`` (linear interpolation between the solver's nodes)."""
        return np.array([np.interp(s, self.s, self.r[:, k]) for k in range(3)]).T


def elastica_cantilever(
    EI: float,
    length: float,
    distributed: Sequence[float] = (0.0, 0.0, 0.0),
    tip_force: Sequence[float] = (0.0, 0.0, 0.0),
    steps: int = 2,
    tolerance: float = 1e-8,
    nodes: int = 51,
) -> ElasticaSolution:
    """The exact elastica of a cantilever clamped at the origin along +z.

    Solves r' = t, t' = m x t / EI, n' = -f, m' = -t x n on 0 <= s <= L with r(0) = 0,
    t(0) = e_z, n(L) = ``tip_force`` [N] and m(L) = 0, for a uniform ``distributed`` force per
    length f [N/m] (a rod's weight: mass per length times gravity). The load is applied in
    ``steps`` equal increments, each solve starting from the last (continuation).

    Raises ``ValueError`` naming an argument, or when solve_bvp does not converge.
    """
    EI = _positive("EI", EI, "N m^2")
    length = _positive("length", length, "m")
    f = _load("distributed", distributed, "N/m")
    P = _load("tip_force", tip_force, "N")
    require_int("steps", steps, 1, MAX_STEPS)
    require_int("nodes", nodes, 3, MAX_NODES)
    require_between("tolerance", tolerance, 1e-15, 1.0)
    s = np.linspace(0.0, length, int(nodes))
    # The unloaded rod: straight along z.
    y = np.zeros((12, s.size))
    y[2] = s
    y[5] = 1.0
    result = None
    for k in range(1, int(steps) + 1):
        fk, Pk = f * k / steps, P * k / steps

        def rhs(_, y, fk=fk):
            t, n, m = y[3:6], y[6:9], y[9:12]
            return np.vstack(
                [
                    t,
                    np.cross(m, t, axis=0) / EI,
                    -np.repeat(fk[:, None], y.shape[1], axis=1),
                    -np.cross(t, n, axis=0),
                ]
            )

        def boundary(ya, yb, Pk=Pk):
            return np.concatenate([ya[0:3], ya[3:6] - [0.0, 0.0, 1.0], yb[6:9] - Pk, yb[9:12]])

        result = scipy.integrate.solve_bvp(rhs, boundary, s, y, tol=tolerance, max_nodes=MAX_NODES)
        if not result.success:
            raise ValueError(
                f"the elastica did not converge at load step {k}/{steps}: {result.message}"
            )
        s, y = result.x, result.y
    return ElasticaSolution(
        s, y[0:3].T, y[3:6].T, y[6:9].T, y[9:12].T, float(np.max(result.rms_residuals))
    )


def pcc_static_shape(
    model: "PccModel",
    tip_force: Sequence[float] = (0.0, 0.0, 0.0),
    steps: int = 4,
    tolerance: float = 1e-12,
) -> np.ndarray:
    """The static equilibrium q of a non-extensible ``PccModel`` under its gravity (the model's
    ``gravity`` field acting on its segment masses) and a ``tip_force`` [N] at the tip:
    K q + G(q) = J_tip(q)^T P, solved by Powell's hybrid method (``scipy.optimize.root``) with the
    load applied in ``steps`` increments. Returns q."""
    from pydrake.multibody.tree import JacobianWrtVariable

    from continuum_drake.pcc.multibody_chain import internal_plant, segment_end_offset

    if model.extensible:
        raise ValueError("pcc_static_shape needs a non-extensible model (the rod is inextensible)")
    P = _load("tip_force", tip_force, "N")
    require_int("steps", steps, 1, MAX_STEPS)
    require_between("tolerance", tolerance, 1e-15, 1.0)
    plant = internal_plant(model)
    context = plant.CreateDefaultContext()
    tip_frame = plant.GetBodyByName(f"seg{model.num_segments - 1}").body_frame()
    tip_point = np.array([0.0, 0.0, segment_end_offset(model)[-1]])
    gravity = model.gravity.copy()

    def residual(q, fraction):
        plant.SetPositions(context, q)
        plant.mutable_gravity_field().set_gravity_vector(gravity * fraction)
        J = plant.CalcJacobianTranslationalVelocity(
            context,
            JacobianWrtVariable.kQDot,
            tip_frame,
            tip_point,
            plant.world_frame(),
            plant.world_frame(),
        )
        return (
            model.stiffness * (q - model.rest_q)
            - plant.CalcGravityGeneralizedForces(context)
            - J.T @ (P * fraction)
        )

    q = model.default_q()
    scale = max(1.0, float(np.abs(model.stiffness).max()))
    for k in range(1, int(steps) + 1):
        solution = scipy.optimize.root(residual, q, args=(k / steps,), method="hybr", tol=tolerance)
        if (
            not np.all(np.isfinite(solution.x))
            or np.abs(residual(solution.x, k / steps)).max() > 1e-8 * scale
        ):
            raise ValueError(
                f"no static equilibrium found at load step {k}/{steps}: {solution.message}"
            )
        q = solution.x
    return q


def pcc_bending_frequencies(model: "PccModel", modes: int = 3) -> np.ndarray:
    """The first ``modes`` bending frequencies [rad/s] of a ``PccModel`` about its straight rest
    configuration, without gravity: the generalized eigenvalues of (K, M) over the v joints
    (bending in the x-z plane; the u joints give the same frequencies)."""
    import scipy.linalg

    require(
        "modes",
        modes,
        lambda x: x == int(x) and 1 <= x <= len(model.v_index),
        f"an integer in 1..{len(model.v_index)}",
    )
    v = model.v_index
    M = model.mass_matrix(model.default_q())[np.ix_(v, v)]
    K = np.diag(model.stiffness[v])
    return np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)[: int(modes)])


__all__ = [
    "EULER_BERNOULLI_ROOTS",
    "ElasticaSolution",
    "bending_stiffness",
    "cantilever_frequencies",
    "elastica_cantilever",
    "pcc_bending_frequencies",
    "pcc_static_shape",
    "rod_section",
]
