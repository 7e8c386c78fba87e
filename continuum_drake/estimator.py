"""Minimum-energy estimate of the curvature distribution inside each section (Ch. 3.3).

String encoders (or tendon lengths) give each section's total bend (U_i, V_i), the sum of its
joints' angles; how the bend is distributed over the section's segments is unobservable.
Section 3.3 takes the distribution with the least potential energy (springs plus gravity).

Two methods:

* ``"sequential"`` (the dissertation's, eq. 3.49-3.57): section by section, distal to
  proximal, each section bending in the single plane of its measured bend (assumption 1);
  the base orientation of a section is the product of the proximal sections' measured bends,
  which splits gravity into the in-plane part (theta* of eq. 3.53-3.54) and the normal part
  (the cos(theta^N) factor of eq. 3.55-3.56); the distal sections load the section's tip.
  One unknown per section, the split theta_i1 (theta_i2 = theta_i - theta_i1), solved by a
  bracketed Newton iteration on the analytic derivative of eq. 3.57 (the dissertation used
  MATLAB's fminsearch). Needs two segments per section.
* ``"joint"``: the model's full potential (springs plus gravity through the model's own
  kinematics: no planar or small-angle projection) minimised over every joint at once,
  subject to every section's measured (U_i, V_i), by ``scipy.optimize.minimize``
  (trust-exact) in the null space of the constraints, with the analytic gradient E + G and a
  Hessian from differences of that gradient.

Both give exactly constant curvature without gravity. Under equal torques on a section's
joints (the dissertation's actuation) the static equilibrium is a stationary point of the
constrained problem (the Lagrange multipliers are the common joint torques), so "joint"
recovers it to solver tolerance, and so does "sequential" for planar configurations.
"""

import logging
import math
import sys
from typing import Any, Optional

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, numeric_value, values
from continuum_drake.kinematics import allen_from_tendons
from continuum_drake.pcc import PccModel

METHODS = ("sequential", "joint")
DEFAULT_MAX_BEND = math.pi
"""Largest accepted total bend theta_i of a section [rad]."""

_log = logging.getLogger(__name__)


class EstimationError(ValueError):
    """A measurement the estimator cannot explain (out of range, wrong shape, not finite)."""


class CurvatureEstimator:
    """Reusable minimum-energy estimator for one ``PccModel`` (see module docstring).

    ``estimate(section_bends, warm_start=None)`` returns (q, info) with info["converged"],
    info["iterations"] and info["gradient_norm"] [N m].
    """

    def __init__(
        self, model, method="joint", max_bend=DEFAULT_MAX_BEND, tolerance=1e-9, solver="newton"
    ):
        if not isinstance(model, PccModel):
            raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if method == "sequential" and model.segments_per_section != 2:
            raise ValueError(
                "method='sequential' (one split per section) needs segments_per_section=2, "
                f"got {model.segments_per_section}"
            )
        if not (0 < max_bend <= 2 * math.pi):
            raise ValueError(f"max_bend must be in (0, 2 pi] rad, got {max_bend}")
        if not tolerance > 0:
            raise ValueError(f"tolerance must be > 0, got {tolerance}")
        if solver not in ("newton", "nelder-mead"):
            raise ValueError(f"solver must be 'newton' or 'nelder-mead', got {solver!r}")
        self.solver = solver
        self.model = model
        self.method = method
        self.max_bend = float(max_bend)
        self.tolerance = float(tolerance)
        self._width = 3 if model.extensible else 2
        if method == "joint":
            self._setup_joint()
        else:
            self._setup_sequential()

    # ------------------------------------------------------------------ input checks
    def check_bends(self, section_bends: ArrayLike) -> np.ndarray:
        """(N, 2) or (N, 3) array of measured (U, V[, s]); raises EstimationError naming the
        section."""
        model = self.model
        bends = np.asarray(section_bends, dtype=float)
        if bends.size == model.num_sections * self._width and bends.ndim == 1:
            bends = bends.reshape(model.num_sections, self._width)
        if bends.shape != (model.num_sections, self._width):
            raise EstimationError(
                f"section_bends must have shape ({model.num_sections}, {self._width}), "
                f"got {bends.shape}"
            )
        for i, row in enumerate(bends):
            if not np.all(np.isfinite(row)):
                raise EstimationError(f"section {i}: measured bend is not finite: {row}")
            theta = math.hypot(row[0], row[1])
            if theta > self.max_bend:
                raise EstimationError(
                    f"section {i}: measured bend {theta:.4f} rad exceeds max_bend "
                    f"{self.max_bend:.4f} rad"
                )
            if model.extensible:
                sec = model.sections[i]
                if not sec.s_min <= row[2] <= sec.s_max:
                    raise EstimationError(
                        f"section {i}: measured arc length {row[2]:.4f} m outside "
                        f"[{sec.s_min:.4f}, {sec.s_max:.4f}] m"
                    )
        return bends

    def constant_curvature(self, bends: np.ndarray) -> np.ndarray:
        """q with each section's bend split equally over its segments (the seed;
        ``PccModel.constant_curvature``)."""
        return self.model.constant_curvature(bends)

    def estimate(
        self, section_bends: ArrayLike, warm_start: Optional[ArrayLike] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """(q, info) for the measured (N, 2) or (N, 3) ``section_bends`` (see the class)."""
        bends = self.check_bends(section_bends)
        if self.method == "sequential":
            return self._sequential(bends)
        if warm_start is not None:
            warm_start = self.model.check_coordinates("warm_start", warm_start)
        return self._joint(bends, warm_start)

    # ------------------------------------------------------------------ sequential
    def _setup_sequential(self):
        """Per-section constants of eq. 3.57, precomputed so a solve is plain float math: the
        joints' coordinates and stiffness, and the translations that place the masses between the
        two joints and the joint between them (either joint placement)."""
        from continuum_drake.pcc.model import ROT_X, SLIDE

        model = self.model
        u_full = np.flatnonzero(model.full_kind == ROT_X)
        slide = model.full_kind == SLIDE
        self._sections = []
        for i in range(model.num_sections):
            j1, j2 = 2 * i, 2 * i + 1
            f1, f2 = u_full[j1], u_full[j2]
            between = [b for b in range(model.num_bodies) if f1 < model.body_joint[b] < f2]
            arms = [
                (
                    model.body_mass[b],
                    [f for f in range(f1, model.body_joint[b] + 1) if slide[f]],
                    model.body_com_offset[b],
                )
                for b in between
            ]
            distal = float(model.body_mass[model.body_joint > f2].sum())
            self._sections.append(
                (
                    model.u_index[j1],
                    model.v_index[j1],
                    model.u_index[j2],
                    model.v_index[j2],
                    model.stiffness[model.u_index[j1]],
                    model.stiffness[model.v_index[j1]],
                    arms,
                    distal,
                    [f for f in range(f1, f2) if slide[f]],
                )
            )

    def _sequential(self, bends):
        model = self.model
        q = model.default_q()
        if model.extensible:
            q[model.s_index] = bends[:, 2]
        full = model.B @ q + model.b0  # the translations (segment lengths, or half lengths)
        tol = self.tolerance
        # Gravity expressed in each section's base frame, from the measured proximal bends
        # (exact for planar robots: the tip rotation of a planar section is its total bend).
        gx, gy, gz = (float(c) for c in model.gravity)
        g_in_base = []
        for i in range(model.num_sections):
            g_in_base.append((gx, gy, gz))
            U, V = float(bends[i, 0]), float(bends[i, 1])
            theta = math.hypot(U, V)
            if theta > 0:
                # Rotate the vector by the inverse of the section's rotation (axis (U, V, 0)).
                kx, ky = U / theta, V / theta
                c, s_ = math.cos(theta), -math.sin(theta)
                dot = kx * gx + ky * gy
                cx, cy, cz = ky * gz, -kx * gz, kx * gy - ky * gx  # k x g
                gx, gy, gz = (
                    gx * c + cx * s_ + kx * dot * (1 - c),
                    gy * c + cy * s_ + ky * dot * (1 - c),
                    gz * c + cz * s_,
                )
        iterations, worst, converged = 0, 0.0, True
        for i in reversed(range(model.num_sections)):  # distal to proximal, as in 3.3.1
            iu1, iv1, iu2, iv2, k_u, k_v, arms, distal, to_joint = self._sections[i]
            U, V = float(bends[i, 0]), float(bends[i, 1])
            theta = math.hypot(U, V)
            if theta < 1e-15:
                continue  # straight section: both joints zero
            gxb, gyb, gzb = g_in_base[i]
            g_d = (V * gxb - U * gyb) / theta  # along the bending direction (phi)
            # Moment arms about the first joint: the masses between the joints at their centres,
            # everything beyond the second joint at that joint.
            W = sum(
                m * (sum(full[f] for f in slides) - offset) for m, slides, offset in arms
            ) + distal * sum(full[f] for f in to_joint)
            k = (k_u * U * U + k_v * V * V) / (theta * theta)  # stiffness in the bending plane
            if self.solver == "newton":
                a, its, residual = _bracketed_newton(k, W, gzb, g_d, theta, tol)
            else:
                a, its, residual = _nelder_mead_split(k, W, gzb, g_d, theta, tol)
            iterations += its
            worst = max(worst, abs(residual))
            converged = converged and abs(residual) <= tol * max(1.0, k)
            q[iu1], q[iv1] = U / theta * a, V / theta * a
            q[iu2], q[iv2] = U / theta * (theta - a), V / theta * (theta - a)
        return q, {"converged": converged, "iterations": iterations, "gradient_norm": worst}

    # ------------------------------------------------------------------ joint
    def _setup_joint(self):
        from continuum_drake.pcc.multibody_chain import internal_plant, multibody_projection

        model = self.model
        rows = []
        for i in range(model.num_sections):
            js = range(i * model.segments_per_section, (i + 1) * model.segments_per_section)
            for index in (model.u_index, model.v_index):
                row = np.zeros(model.nq)
                row[index[list(js)]] = 1.0
                rows.append(row)
            if model.extensible:
                row = np.zeros(model.nq)
                row[model.s_index[i]] = 1.0
                rows.append(row)
        self._Z = scipy.linalg.null_space(np.array(rows))  # q = q_p + Z z keeps every measurement
        self._plant = internal_plant(model)
        self._context = self._plant.CreateDefaultContext()
        self._P, self._p0 = multibody_projection(model)

    def _gravity(self, q):
        """(P_g, G) from Drake's multibody algebra: potential [J] and dP_g/dq [N m or N]."""
        if not np.all(np.isfinite(q)):  # Drake's SetPositions would abort the process
            raise EstimationError(f"the solver reached non-finite coordinates: {q}")
        self._plant.SetPositions(self._context, self._P @ q + self._p0)
        potential = self._plant.CalcPotentialEnergy(self._context)
        G = -self._P.T @ self._plant.CalcGravityGeneralizedForces(self._context)
        return potential, G

    def _joint(self, bends, warm_start):
        model = self.model
        Z = self._Z
        q_p = self.constant_curvature(bends)
        k, rest = model.stiffness, model.rest_q
        z = (
            np.zeros(Z.shape[1])
            if warm_start is None
            else Z.T @ (np.asarray(warm_start, dtype=float) - q_p)
        )
        KZ = Z.T @ (k[:, None] * Z)

        def energy(z):
            q = q_p + Z @ z
            potential, G = self._gravity(q)
            dq = q - rest
            return potential + 0.5 * dq @ (k * dq), Z.T @ (G + k * dq), q

        def hessian(q):
            h = 1e-6
            H = np.empty_like(KZ)
            for c in range(Z.shape[1]):
                H[:, c] = (
                    Z.T
                    @ (self._gravity(q + h * Z[:, c])[1] - self._gravity(q - h * Z[:, c])[1])
                    / (2 * h)
                )
            return KZ + 0.5 * (H + H.T)

        # Damped Newton with a backtracking line search on the energy; the Hessian (springs
        # plus a central difference of the analytic gravity gradient) is positive definite
        # near the hanging minimum. Falls back to scipy's trust-region solver otherwise.
        value, gradient, q = energy(z)
        for iteration in range(30):
            if np.abs(gradient).max() <= self.tolerance:
                return q, {
                    "converged": True,
                    "iterations": iteration,
                    "gradient_norm": float(np.abs(gradient).max()),
                }
            try:
                factor = scipy.linalg.cho_factor(hessian(q))
            except np.linalg.LinAlgError:
                break
            step = -scipy.linalg.cho_solve(factor, gradient)
            t = 1.0
            while t > 1e-8:
                trial = energy(z + t * step)
                if trial[0] <= value + 1e-4 * t * (gradient @ step):
                    break
                t *= 0.5
            z = z + t * step
            value, gradient, q = trial
        result = scipy.optimize.minimize(
            lambda x: energy(x)[:2],
            z,
            jac=True,
            hess=lambda x: hessian(q_p + Z @ x),
            method="trust-exact",
            options={"gtol": self.tolerance, "maxiter": 200},
        )
        q = q_p + Z @ result.x
        gradient_norm = float(np.abs(result.jac).max()) if result.jac.size else 0.0
        return q, {
            "converged": gradient_norm <= self.tolerance,
            "iterations": 30 + int(result.nit),
            "gradient_norm": gradient_norm,
        }


def _bracketed_newton(k, W, g_z, g_d, theta, tolerance, max_iterations=60):
    """Split a of eq. 3.57: root of dPi/da = k (2a - theta) - W (g_d cos a - g_z sin a).

    The spring term dominates beyond |a - theta/2| = W |g| / 2k, which brackets the root;
    Newton steps that leave the bracket are replaced by bisection. Returns (a, iterations,
    dPi/da at a [N m]).
    """
    if k <= 0:
        raise EstimationError("the sequential split needs a positive bending stiffness")
    w = 1.01 * W * math.hypot(g_z, g_d) / (2 * k) + 1e-12
    lo, hi = theta / 2 - w, theta / 2 + w
    a = theta / 2
    for iteration in range(max_iterations):
        sin_a, cos_a = math.sin(a), math.cos(a)
        f = k * (2 * a - theta) - W * (g_d * cos_a - g_z * sin_a)
        if abs(f) <= tolerance:
            return a, iteration, f
        if f > 0:
            hi = a
        else:
            lo = a
        slope = 2 * k + W * (g_d * sin_a + g_z * cos_a)
        step = a - f / slope if slope > 0 else lo - 1.0
        a = step if lo < step < hi else 0.5 * (lo + hi)
        if hi - lo < 1e-15:
            break
    return a, max_iterations, k * (2 * a - theta) - W * (g_d * math.cos(a) - g_z * math.sin(a))


def _nelder_mead_split(k, W, g_z, g_d, theta, tolerance):
    """The dissertation's route for the same split: derivative-free Nelder-Mead (fminsearch)
    on eq. 3.57 itself, seeded with constant curvature. For benchmarks and comparison."""

    def energy(x):
        a = x[0]
        return 0.5 * k * (a * a + (theta - a) ** 2) - W * (g_z * math.cos(a) + g_d * math.sin(a))

    result = scipy.optimize.minimize(
        energy,
        [theta / 2],
        method="Nelder-Mead",
        options={"xatol": tolerance / max(k, 1.0), "fatol": 1e-16, "maxiter": 2000},
    )
    a = float(result.x[0])
    return a, int(result.nfev), k * (2 * a - theta) - W * (g_d * math.cos(a) - g_z * math.sin(a))


def estimate_curvature_distribution(
    model: PccModel,
    section_bends: ArrayLike,
    method: str = "joint",
    warm_start: Optional[ArrayLike] = None,
) -> np.ndarray:
    """Joint angles q (``PccModel`` layout) of least potential energy with the measured bends.

    ``section_bends``: (N, 2) measured total (U_i, V_i) per section [rad] (the sum of its
    joints' angles, as ``PccPlant``'s ``section_bends`` output), (N, 3) with s [m] when
    extensible. Raises ``EstimationError`` (a ValueError) naming the section for a bend beyond
    ``DEFAULT_MAX_BEND`` or a non-finite value; warns when the solver does not converge.
    """
    q, info = CurvatureEstimator(model, method).estimate(section_bends, warm_start)
    if not info["converged"]:
        _log.warning("curvature estimate did not converge: %s", info)
    return q


@TemplateSystem.define(
    "MinimumEnergyEstimator_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS
)
def MinimumEnergyEstimator_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Section 3.3's estimator as a Drake system.

        .. pydrake_system::

            name: MinimumEnergyEstimator
            input_ports:
            - section_bends (or tendon_lengths)
            output_ports:
            - q_estimate
            - converged

        Input ``section_bends`` (N x 2 flattened [rad], N x 3 with s [m] when extensible), or
        with ``input="tendon_lengths"`` the 3N tendon lengths [m] converted per section by
        Table 2.1 (``allen_from_tendons`` with each section's d). Output ``q_estimate`` (nq) and
        ``converged`` (1.0 when the solve met the tolerance, else 0.0; unconverged solves are
        also logged). Bad measurements raise ``EstimationError`` naming the section.

        Both outputs read one solve, ``estimator.estimate(bends)``, held in the cache entry
        ``solve_cache`` (a (q, info) pair) that depends on the input port only: it is solved
        once per new measurement (a repeated one costs nothing) and the system has no state.
        Every solve starts from constant curvature, so the output is a function of the input
        alone. Warm-starting from the previous solution would change the estimate by < 1e-9
        rad (the solver tolerance; 4e-10 rad measured) and save time only when consecutive
        measurements are close (3 sections: 0.46 instead of 0.96 ms per solve on a slow sweep
        sampled at 26 Hz; no gain on a 100 Hz transient), at the price of state.

        Scalar-templated (float, AutoDiffXd) so that a diagram holding it supports ``Clone()``
        (Drake clones a double system through AutoDiffXd and back); it runs in float.
        """

        def _construct(
            self,
            model,
            method="joint",
            input="section_bends",
            max_bend=DEFAULT_MAX_BEND,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if input not in ("section_bends", "tendon_lengths"):
                raise ValueError(
                    f"input must be 'section_bends' or 'tendon_lengths', got {input!r}"
                )
            self.estimator = CurvatureEstimator(model, method, max_bend)
            self.model = model
            self.input_kind = input
            width = 3 if model.extensible else 2
            size = model.num_sections * (3 if input == "tendon_lengths" else width)
            self._input = self.DeclareVectorInputPort(input, size)
            self.solve_cache = self.DeclareCacheEntry(
                "minimum-energy solve (q, info)",
                ValueProducer(
                    allocate=AbstractValue.Make((model.default_q(), {"converged": False})).Clone,
                    calc=self._calc_solve,
                ),
                prerequisites_of_calc={self._input.ticket()},
            )
            solve_only = {self.solve_cache.ticket()}
            self.DeclareVectorOutputPort(
                "q_estimate", model.nq, self._calc_q, prerequisites_of_calc=solve_only
            )
            self.DeclareVectorOutputPort(
                "converged", 1, self._calc_converged, prerequisites_of_calc=solve_only
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.model,
                other.estimator.method,
                other.input_kind,
                other.estimator.max_bend,
                converter=converter,
            )

        def _bends(self, measurement):
            if not np.all(np.isfinite(measurement)):
                raise EstimationError(
                    f"MinimumEnergyEstimator input port '{self.input_kind}' is not finite: "
                    f"{measurement}"
                )
            if self.input_kind == "section_bends":
                return measurement
            rows = []
            for i, sec in enumerate(self.model.sections):
                u, v, s = allen_from_tendons(measurement[3 * i : 3 * i + 3], sec.d)
                rows.append([u, v, s] if self.model.extensible else [u, v])
            return np.array(rows)

        def _calc_solve(self, context, value):
            try:
                q, info = self.estimator.estimate(self._bends(values(self._input.Eval(context))))
            except EstimationError as error:
                raise EstimationError(
                    f"MinimumEnergyEstimator '{self.get_name()}' input port '{self.input_kind}' "
                    f"at t = {numeric_value(context.get_time()):.6g} s: {error}"
                ) from error
            if not info["converged"]:
                _log.warning(
                    "MinimumEnergyEstimator: solve did not converge at t = %g: %s",
                    context.get_time(),
                    info,
                )
            value.set_value((q, info))

        def _calc_q(self, context, output):
            output.SetFromVector(self.solve_cache.Eval(context)[0])

        def _calc_converged(self, context, output):
            output.SetFromVector([1.0 if self.solve_cache.Eval(context)[1]["converged"] else 0.0])

    return Impl


MinimumEnergyEstimator = MinimumEnergyEstimator_[None]
"""``MinimumEnergyEstimator_[float]``: ``MinimumEnergyEstimator(model, method, input,
max_bend)``."""


def _angle_between(Ra, Rb):
    """Rotation angle of Ra^T Rb [rad], from ||Ra - Rb||_F = 2 sqrt(2) sin(angle / 2)
    (accurate for small angles, unlike acos of the trace)."""
    return 2.0 * math.asin(min(1.0, np.linalg.norm(Ra - Rb) / (2.0 * math.sqrt(2.0))))


def orientation_errors(model: PccModel, q_estimate: ArrayLike, q_true: ArrayLike) -> np.ndarray:
    """(N, 2) angles [rad] between estimated and true mid-point and tip orientations of each
    section, relative to that section's base: what three IMUs per section (base, mid-point,
    tip) measure in 3.3.2."""
    est, true = model.segment_transforms(q_estimate), model.segment_transforms(q_true)
    n = model.segments_per_section
    errors = []
    for i in range(model.num_sections):
        base_est = np.eye(3) if i == 0 else est[i * n - 1][:3, :3]
        base_true = np.eye(3) if i == 0 else true[i * n - 1][:3, :3]
        row = []
        for j in (i * n + n // 2 - 1, (i + 1) * n - 1):
            row.append(_angle_between(base_est.T @ est[j][:3, :3], base_true.T @ true[j][:3, :3]))
        errors.append(row)
    return np.array(errors)
