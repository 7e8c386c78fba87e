"""Identification of a PCC model's section stiffness, damping and torque scale from a log.

The dynamics M(q) qdd + C(q, qd) qd + G(q) + K (q - q_rest) + D qd = c tau (eq. 3.26) are linear
in the joint stiffnesses K, dampers D and a per-section torque scale c, with the inertia of the
model known (its masses and lengths). ``identify_section_parameters`` differentiates the logged
q with a Savitzky-Golay filter, evaluates the rigid-body part M qdd + C qd + G with Drake's
inverse dynamics, and solves the stacked equations for each section's (k_u, k_v, b_u, b_v[, k_s,
b_s][, c]) by linear least squares, with confidence intervals from the residual variance. The
dissertation compares simulated and measured responses with a torque scale (Table 3.2); this
is the same fit done by regression.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Optional

import numpy as np
import scipy.signal
import scipy.stats
from numpy.typing import ArrayLike

from continuum_drake.params import SectionParams
from continuum_drake.pcc.model import PccModel
from continuum_drake.validation import require, require_between, require_bool

SECTION_PARAMETERS = ("k_u", "k_v", "b_u", "b_v", "k_s", "b_s", "torque_scale")
"""The fitted parameters of one section, in ``SectionFit`` order: ``SectionParams``' k_u, k_v
[N m/rad], b_u, b_v [N m s/rad] (per joint of the two-segment model, Table 3.1), k_s [N/m], b_s
[N s/m] (extensible sections) and the torque scale c (logged tau times c is the torque that
acted)."""


@dataclass(frozen=True)
class SectionFit:
    """One section's fitted parameters: ``values`` and ``half_widths`` of their confidence
    intervals (at ``confidence``) by name (``SECTION_PARAMETERS``; absent when not fitted)."""

    values: dict
    half_widths: dict
    confidence: float

    def interval(self, name: str) -> tuple[float, float]:
        """(low, high) of the confidence interval of parameter ``name``."""
        return self.values[name] - self.half_widths[name], self.values[name] + self.half_widths[
            name
        ]


@dataclass(frozen=True)
class IdentificationResult:
    """Per section a ``SectionFit``; ``rms_residual`` of the fit [N m]; ``samples`` used."""

    sections: tuple
    rms_residual: float
    samples: int

    def section_params(self, model: PccModel) -> tuple[SectionParams, ...]:
        """The model's ``SectionParams`` with the fitted stiffness and damping (not the scale)."""
        from dataclasses import replace

        out = []
        for section, fit in zip(model.sections, self.sections):
            changes = {k: v for k, v in fit.values.items() if k != "torque_scale"}
            out.append(replace(section, **changes))
        return tuple(out)


MAX_SAMPLES = 10_000_000
"""Most samples a log may have."""

SAMPLE_INTERVAL = (1e-6, 1e3)
"""Range of a log's sample interval [s]: beyond it the derivatives overflow or vanish."""

MAX_COORDINATE = 1e3
"""Largest |q| entry of a log [rad, m] (a PCC section bends a few radians)."""

MAX_FORCE = 1e9
"""Largest |tau| entry of a log [N m, N]."""


def _derivatives(times, q, window, order):
    dt = float(np.mean(np.diff(times)))
    if np.max(np.abs(np.diff(times) - dt)) > 1e-6 * dt:
        raise ValueError("times must be uniformly spaced (resample the log first)")
    smooth = scipy.signal.savgol_filter(q, window, order, axis=0)
    qd = scipy.signal.savgol_filter(q, window, order, deriv=1, delta=dt, axis=0)
    qdd = scipy.signal.savgol_filter(q, window, order, deriv=2, delta=dt, axis=0)
    return smooth, qd, qdd


def identify_section_parameters(
    model: PccModel,
    times: ArrayLike,
    q: ArrayLike,
    tau: ArrayLike,
    fit_torque_scale: bool = True,
    window: int = 31,
    order: int = 4,
    confidence: float = 0.95,
    parameters: Optional[Sequence[str]] = None,
) -> IdentificationResult:
    """Fit every section's stiffness, damping (and torque scale) to a logged trajectory.

    Args:
        model: the ``PccModel`` whose inertia and geometry are trusted (its stiffness and
            damping are not used).
        times: (T,) uniformly spaced sample times [s].
        q: (T, nq) logged coordinates (noisy measurements are fine: they are smoothed).
        tau: (T, nq) the generalized forces that were commanded [N m, N].
        fit_torque_scale: also fit one scale c per section (the torque that acted is c tau).
        window, order: the Savitzky-Golay filter's odd window length (samples) and polynomial
            order, for smoothing and differentiating q.
        confidence: level of the returned intervals, in (0, 1).
        parameters: names from ``SECTION_PARAMETERS`` to fit (default all that apply); the
            others keep the model's values (e.g. ``("k_v", "b_v")`` for a log of bending in the
            x-z plane only, which cannot excite the u joints).
    Returns an ``IdentificationResult``; ``ValueError`` naming the argument for bad input or
    when the log does not excite a parameter (a singular regression).
    """
    if not isinstance(model, PccModel):
        raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
    require_bool("fit_torque_scale", fit_torque_scale)
    if parameters is None:
        parameters = SECTION_PARAMETERS
    if isinstance(parameters, str) or not all(
        isinstance(p, str) and p in SECTION_PARAMETERS for p in parameters
    ):
        raise ValueError(
            f"parameters must name some of {SECTION_PARAMETERS}, got {parameters!r:.100}"
        )
    fitted = set(parameters)
    if not fit_torque_scale:
        fitted.discard("torque_scale")
    require("confidence", confidence, lambda x: 0 < x < 1, "a number in (0, 1)")
    times = np.asarray(times, dtype=float)
    q = np.asarray(q, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if (
        times.ndim != 1
        or times.size < 3
        or not np.all(np.isfinite(times))
        or np.any(np.diff(times) <= 0)
    ):
        raise ValueError(
            "times must be a 1-D increasing array of at least 3 finite sample times [s]"
        )
    if times.size > MAX_SAMPLES:
        raise ValueError(f"times must have at most {MAX_SAMPLES} samples, got {times.size}")
    require_between("times' sample interval", float(np.mean(np.diff(times))), *SAMPLE_INTERVAL, "s")
    for name, x, limit in (("q", q, MAX_COORDINATE), ("tau", tau, MAX_FORCE)):
        if x.shape != (times.size, model.nq) or not np.all(np.isfinite(x)):
            raise ValueError(
                f"{name} must be a finite array of shape ({times.size}, {model.nq}), got {x.shape}"
            )
        if np.abs(x).max() > limit:
            raise ValueError(
                f"{name} must have entries of magnitude at most {limit:g}, got {np.abs(x).max():g}"
            )
    require(
        "window",
        window,
        lambda x: x == int(x) and x >= 3 and x % 2 == 1 and x <= times.size,
        f"an odd integer in 3..{times.size} (samples)",
    )
    require(
        "order",
        order,
        lambda x: x == int(x) and 2 <= x < window,
        f"an integer in 2..{int(window) - 1}",
    )
    q, qd, qdd = _derivatives(times, q, int(window), int(order))
    edge = int(window) // 2  # the filter's ends are extrapolated: leave them out
    rows = slice(edge, times.size - edge)
    q, qd, qdd, tau = q[rows], qd[rows], qdd[rows], tau[rows]

    from pydrake.multibody.tree import MultibodyForces

    from continuum_drake.pcc.multibody_chain import internal_plant, multibody_projection

    plant = internal_plant(model)
    context = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    P, p0 = multibody_projection(model)
    rigid = np.empty_like(q)
    for k in range(q.shape[0]):
        plant.SetPositionsAndVelocities(context, np.concatenate([P @ q[k] + p0, P @ qd[k]]))
        plant.CalcForceElementsContribution(context, forces)  # gravity
        # M qdd + C qd - tau_gravity on the plant's coordinates, projected onto q.
        rigid[k] = P.T @ plant.CalcInverseDynamics(context, P @ qdd[k], forces)

    # Regressor: rigid = c tau - K (q - q_rest) - D qd, per section's parameters; a parameter that
    # is not fitted moves its known term to the left.
    names, columns = [], []
    known = np.zeros_like(q) if "torque_scale" in fitted else tau.copy()
    n = model.segments_per_section
    for i, section in enumerate(model.sections):
        joints = range(i * n, (i + 1) * n)
        u, v = model.u_index[list(joints)], model.v_index[list(joints)]
        terms = [
            ("k_u", u, q - model.rest_q, n / 2.0),
            ("k_v", v, q - model.rest_q, n / 2.0),
            ("b_u", u, qd, n / 2.0),
            ("b_v", v, qd, n / 2.0),
        ]  # each joint carries k n / 2 (b n / 2)
        if model.extensible:
            s = [model.s_index[i]]
            terms += [("k_s", s, q - model.rest_q, 1.0), ("b_s", s, qd, 1.0)]
        for name, index, x, weight in terms:
            column = np.zeros_like(q)
            column[:, index] = -weight * x[:, index]
            if name in fitted:
                names.append((i, name))
                columns.append(column)
            else:
                known += getattr(section, name) * column
        if "torque_scale" in fitted:
            column = np.zeros_like(q)
            coordinates = list(u) + list(v) + ([model.s_index[i]] if model.extensible else [])
            column[:, coordinates] = tau[:, coordinates]
            names.append((i, "torque_scale"))
            columns.append(column)
    if not columns:
        raise ValueError("parameters leaves nothing to fit")
    A = np.stack([c.ravel() for c in columns], axis=1)
    y = (rigid - known).ravel()
    scale = np.linalg.norm(A, axis=0)
    if np.any(scale == 0):
        missing = [f"section {i} {name}" for (i, name), s in zip(names, scale) if s == 0]
        raise ValueError(f"the log does not excite {', '.join(missing)}")
    theta, _, rank, singular = np.linalg.lstsq(A / scale, y, rcond=None)
    if rank < A.shape[1] or singular[-1] < 1e-10 * singular[0]:
        raise ValueError(
            "the log does not excite every parameter independently (singular regression): "
            "use richer inputs (both bending directions, varied amplitudes)"
        )
    theta = theta / scale
    if not np.all(np.isfinite(theta)):
        raise ValueError("the regression gave non-finite parameters: check q, tau and times")
    residual = y - A @ theta
    dof = max(1, y.size - theta.size)
    sigma2 = float(residual @ residual) / dof
    covariance = sigma2 * np.linalg.inv(A.T @ A)
    quantile = scipy.stats.t.ppf(0.5 + confidence / 2, dof)
    fits = []
    for i in range(model.num_sections):
        values, widths = {}, {}
        for k, (section, name) in enumerate(names):
            if section == i:
                values[name] = float(theta[k])
                widths[name] = float(quantile * math.sqrt(covariance[k, k]))
        fits.append(SectionFit(values, widths, float(confidence)))
    return IdentificationResult(
        tuple(fits), math.sqrt(float(residual @ residual) / y.size), int(q.shape[0])
    )


__all__ = [
    "SECTION_PARAMETERS",
    "SectionFit",
    "IdentificationResult",
    "identify_section_parameters",
]
