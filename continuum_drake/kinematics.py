"""Constant-curvature kinematics of one continuum section and of a chain (Ch. 2.1).

Two parameterisations of the same arc (Table 2.1, Fig. 2.1):

* Allen (u, v, s): u is the rotation about the base x axis, v about the base y axis,
  theta = sqrt(u^2 + v^2) the total bend [rad], s the backbone arc length [m].
  Positive v bends the tip towards +x, positive u towards -y.
* Jones (s, kappa, phi): arc length s [m], curvature kappa [1/m], and phi [rad], the
  direction of bending measured from the base x axis (tendon 1 on the x axis, Fig. 2.2);
  [u, v] = [-theta sin(phi), theta cos(phi)], theta = s kappa.

Tendons (or muscles) 1, 2, 3 sit at 0, 120 and 240 degrees about the backbone at radius d
[m]; their lengths follow eq. 2.6-2.8.

Every function here is scalar-generic: float, AutoDiffXd and symbolic Expression
arguments all work. The functions zeta(theta) = sin(theta)/theta and
gamma(theta) = (cos(theta) - 1)/theta^2 are evaluated from t = theta^2 with a Taylor
series near zero, so the transforms are exact and smooth at the straight configuration and
their AutoDiffXd derivatives there are finite and correct.
"""

import math

import numpy as np

from continuum_drake._scalar import check_finite, check_positive, select_below, sqrt

SQRT3 = math.sqrt(3.0)

# Below t = theta^2 = 1e-2 the series to theta^8 is exact to ~1e-18.
_SERIES_THRESHOLD = 1e-2


def _zeta_of_t(t):
    """sin(theta)/theta as a function of t = theta^2."""
    return select_below(
        t,
        _SERIES_THRESHOLD,
        lambda t: 1.0 - t / 6.0 + t * t / 120.0 - t**3 / 5040.0 + t**4 / 362880.0,
        lambda t: np.sin(sqrt(t)) / sqrt(t),
    )


def _gamma_of_t(t):
    """(cos(theta) - 1)/theta^2 as a function of t = theta^2."""
    return select_below(
        t,
        _SERIES_THRESHOLD,
        lambda t: -0.5 + t / 24.0 - t * t / 720.0 + t**3 / 40320.0 - t**4 / 3628800.0,
        lambda t: (np.cos(sqrt(t)) - 1.0) / t,
    )


def allen_transform(u, v, s):
    """Homogeneous transform base -> tip of one section in the Allen model, eq. 2.3.

    Args:
        u, v: bend angles about the base x and y axes [rad].
        s: arc length [m], > 0.
    Returns:
        4x4 array (float, or object dtype for AutoDiffXd / Expression).
    """
    check_finite("u", u)
    check_finite("v", v)
    check_positive("s", s)
    t = u * u + v * v
    zeta = _zeta_of_t(t)
    gamma = _gamma_of_t(t)
    cos_theta = 1.0 + gamma * t
    return np.array(
        [
            [gamma * v * v + 1.0, -gamma * u * v, zeta * v, -gamma * s * v],
            [-gamma * u * v, gamma * u * u + 1.0, -zeta * u, gamma * s * u],
            [-zeta * v, zeta * u, cos_theta, zeta * s],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def jones_transform(s, kappa, phi):
    """Homogeneous transform base -> tip of one section in the Jones model, eq. 2.2.

    The dissertation prints the rotation block of eq. 2.2 transposed (its end-frame z axis
    is then not the backbone tangent); this is the corrected form of Webster and Jones
    (2010), equal to ``allen_transform`` for converted parameters. Smooth as kappa -> 0.

    Args:
        s: arc length [m], > 0.
        kappa: curvature [1/m].
        phi: bending direction from the base x axis [rad].
    """
    check_positive("s", s)
    check_finite("kappa", kappa)
    check_finite("phi", phi)
    t = (s * kappa) * (s * kappa)
    zeta = _zeta_of_t(t)
    gamma = _gamma_of_t(t)
    c_th = 1.0 + gamma * t  # cos(s kappa)
    s_th = s * kappa * zeta  # sin(s kappa)
    one_minus_c_over_kappa = -s * s * kappa * gamma  # (1 - cos(s kappa)) / kappa
    c_phi = np.cos(phi)
    s_phi = np.sin(phi)
    return np.array(
        [
            [c_phi * c_phi * (c_th - 1.0) + 1.0, s_phi * c_phi * (c_th - 1.0), c_phi * s_th,
             c_phi * one_minus_c_over_kappa],
            [s_phi * c_phi * (c_th - 1.0), c_phi * c_phi * (1.0 - c_th) + c_th, s_phi * s_th,
             s_phi * one_minus_c_over_kappa],
            [-c_phi * s_th, -s_phi * s_th, c_th, s * zeta],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def allen_to_jones(u, v, s):
    """Allen (u, v, s) -> Jones (s, kappa, phi), Table 2.1.

    theta = sqrt(u^2 + v^2), kappa = theta / s [1/m], phi = atan2(-u, v) [rad] in (-pi, pi].
    phi is undefined for a straight section; it is then returned as 0.
    """
    check_finite("u", u)
    check_finite("v", v)
    check_positive("s", s)
    theta = sqrt(u * u + v * v)
    return s, theta / s, np.arctan2(-u, v)


def jones_to_allen(s, kappa, phi):
    """Jones (s, kappa, phi) -> Allen (u, v, s), Table 2.1: [u, v] = theta [-sin phi, cos phi]."""
    check_positive("s", s)
    check_finite("kappa", kappa)
    check_finite("phi", phi)
    theta = s * kappa
    return -theta * np.sin(phi), theta * np.cos(phi), s


def tendon_lengths(u, v, s, d):
    """Lengths [m] of tendons 1, 2, 3 at 0, 120, 240 degrees and radius d [m], eq. 2.6-2.8."""
    check_finite("u", u)
    check_finite("v", v)
    check_positive("s", s)
    check_positive("d", d)
    return np.array(
        [
            s - d * v,
            s + d * v / 2.0 + SQRT3 * d * u / 2.0,
            s + d * v / 2.0 - SQRT3 * d * u / 2.0,
        ]
    )


def tendon_jacobian(d):
    """3x3 Jacobian d(l1, l2, l3)/d(u, v, s) of eq. 2.6-2.8 [m/rad, m/rad, 1]."""
    check_positive("d", d)
    return np.array(
        [
            [0.0, -d, 1.0],
            [SQRT3 * d / 2.0, d / 2.0, 1.0],
            [-SQRT3 * d / 2.0, d / 2.0, 1.0],
        ]
    )


def block_tendon_jacobian(offsets):
    """Block-diagonal (3N, 3N) tendon Jacobian of N sections with tendon radii ``offsets`` [m]:
    the N sections' tendon lengths are this matrix times their stacked (u, v, s)."""
    offsets = list(offsets)
    J = np.zeros((3 * len(offsets), 3 * len(offsets)))
    for i, d in enumerate(offsets):
        J[3 * i: 3 * i + 3, 3 * i: 3 * i + 3] = tendon_jacobian(d)
    return J


def _check_tendons(l, d):
    l = np.asarray(l)
    if l.shape != (3,):
        raise ValueError(f"l must have shape (3,), got {l.shape}")
    check_positive("d", d)
    check_finite("l", l)
    return l


def allen_from_tendons(l, d):
    """Allen (u, v, s) from three tendon lengths l [m] at radius d [m], Table 2.1 (2.1.1-2.1.3).

    The exact inverse of ``tendon_lengths``.
    """
    l1, l2, l3 = _check_tendons(l, d)
    s = (l1 + l2 + l3) / 3.0
    check_positive("mean tendon length (arc length s)", s)
    return (l2 - l3) / (d * SQRT3), (s - l1) / d, s


def jones_from_tendons(l, d, n=None):
    """Jones (s, kappa, phi) from tendon lengths, Table 2.1's left column.

    Table 2.1 follows Jones's convention, tendon 1 on the base *Y* axis (tendons 2, 3 at
    210 and 330 degrees), so the phi returned here is measured in that frame:
    phi_jones = atan2(sqrt(3) (l2 + l3 - 2 l1), 3 (l2 - l3)) (the printed formula is garbled).
    With tendon 1 on the x axis, as everywhere else in this package (Fig. 2.2), the same
    physical bend has phi = phi_jones - pi/2.

    kappa = 2 sqrt(l1^2 + l2^2 + l3^2 - l1 l2 - l2 l3 - l1 l3) / (d (l1 + l2 + l3)).
    For tendons routed through ``n`` discrete spacers (chord lengths), Table 2.1 gives
    s = n d (l1 + l2 + l3) / R sin(R / (3 n d)), R the square root above; for continuous
    tendons (eq. 2.6-2.8, ``n=None``, the n -> infinity limit) s = (l1 + l2 + l3) / 3, and the
    result is then the exact inverse of ``tendon_lengths``.
    """
    l1, l2, l3 = _check_tendons(l, d)
    total = l1 + l2 + l3
    check_positive("sum of tendon lengths", total)
    # Sum of squared pairwise differences / 2, written so that it is never negative.
    r2 = ((l1 - l2) ** 2 + (l2 - l3) ** 2 + (l1 - l3) ** 2) / 2.0
    r = sqrt(r2)
    kappa = 2.0 * r / (d * total)
    if n is None:
        s = total / 3.0
    else:
        if int(n) != n or n < 1:
            raise ValueError(f"n must be a positive integer number of spacers, got {n}")
        # n d total / r * sin(r / (3 n d)) = (total / 3) * zeta((r / (3 n d))^2)
        s = total / 3.0 * _zeta_of_t(r2 / (3.0 * n * d) ** 2)
    phi = np.arctan2(SQRT3 * (l2 + l3 - 2.0 * l1), 3.0 * (l2 - l3))
    return s, kappa, phi


def backbone_points(u, v, s, n):
    """(n, 3) points [m] along the constant-curvature arc, base (row 0) to tip (row n-1).

    A sub-arc of fraction f of the section has Allen parameters (f u, f v, f s).
    """
    if int(n) != n or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n}")
    check_finite("u", u)
    check_finite("v", v)
    check_positive("s", s)
    rows = [[0.0 * s, 0.0 * s, 0.0 * s]]
    for f in np.linspace(0.0, 1.0, int(n))[1:]:
        rows.append(list(allen_transform(f * u, f * v, f * s)[:3, 3]))
    return np.array(rows)


def _check_sections(q):
    q = np.asarray(q)
    if q.ndim != 2 or q.shape[1] != 3 or q.shape[0] < 1:
        raise ValueError(f"q must be an (N, 3) array of (u, v, s) per section, got shape {q.shape}")
    return q


def section_transforms(q):
    """Base -> section-tip transforms of a multi-section robot.

    Args:
        q: (N, 3) array of Allen (u, v, s) per section, base to tip.
    Returns:
        list of N 4x4 arrays; entry i is the transform from the robot base to the tip of
        section i (each section's base frame is the previous section's tip frame).
    """
    q = _check_sections(q)
    transforms = []
    current = None
    for i, (u, v, s) in enumerate(q):
        try:
            local = allen_transform(u, v, s)
        except ValueError as error:
            raise ValueError(f"section {i}: {error}") from None
        current = local if current is None else current @ local
        transforms.append(current)
    return transforms


def robot_backbone_points(q, points_per_section=20):
    """(N * (points_per_section - 1) + 1, 3) backbone points [m] of a multi-section robot."""
    q = _check_sections(q)
    points = [np.zeros(3)]
    base = np.eye(4)
    for u, v, s in q:
        local = backbone_points(u, v, s, points_per_section)[1:]
        points.extend(base[:3, :3] @ p + base[:3, 3] for p in local)
        base = base @ allen_transform(u, v, s)
    return np.array(points)


__all__ = [
    "allen_transform",
    "jones_transform",
    "allen_to_jones",
    "jones_to_allen",
    "tendon_lengths",
    "tendon_jacobian",
    "block_tendon_jacobian",
    "allen_from_tendons",
    "jones_from_tendons",
    "backbone_points",
    "section_transforms",
    "robot_backbone_points",
]
