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
arguments all work (numpy scalars such as ``np.float32`` count as floats). Invalid arguments
raise ``ValueError`` naming the argument (``continuum_drake.validation``'s convention): a
non-scalar, string or bool angle or length, a NaN or infinite value, s or d <= 0, tendon lengths
no constant-curvature section has (see ``allen_from_tendons``), and float arguments so large
that the result would overflow. The functions zeta(theta) = sin(theta)/theta and
gamma(theta) = (cos(theta) - 1)/theta^2 are evaluated from t = theta^2 with a Taylor
series near zero, so the transforms are exact and smooth at the straight configuration and
their AutoDiffXd derivatives there are finite and correct.
"""

import math
import numbers
from collections.abc import Sequence
from typing import Optional, Union

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable

from continuum_drake._scalar import (
    Scalar,
    ScalarVector,
    check_finite,
    check_positive,
    numeric_value,
    select_below,
    sqrt,
)
from continuum_drake.validation import is_number, require_int

MAX_BEND = 2.0 * math.pi
"""Largest total bend theta [rad] ``allen_from_tendons`` and ``jones_from_tendons`` return: a
constant-curvature arc bent further overlaps itself, so tendon lengths asking for more are
rejected (they belong to no section)."""

MAX_POINTS = 100_000
"""Most points ``backbone_points`` and ``robot_backbone_points`` compute per section."""

SQRT3 = math.sqrt(3.0)

# Below t = theta^2 = 1e-2 the series to theta^8 is exact to ~1e-18.
_SERIES_THRESHOLD = 1e-2

SectionCoordinates = Union[np.ndarray, Sequence[Sequence[Scalar]]]
"""(N, 3) Allen (u, v, s) per section, base to tip: an array or nested sequences."""


def _scalar(name, x):
    """``x`` as a scalar argument (float, int, numpy scalar or 0-d array, AutoDiffXd,
    Expression, Variable), finite; ``ValueError`` naming ``name`` otherwise."""
    if type(x) is float and x - x == 0.0:  # the common cases: a finite float or AutoDiffXd
        return x
    if type(x) is AutoDiffXd and math.isfinite(x.value()):
        return x
    if isinstance(x, np.ndarray) and x.ndim == 0:
        x = x[()]
    if isinstance(x, (bool, np.bool_)) or not isinstance(
        x, (numbers.Real, AutoDiffXd, Expression, Variable)
    ):
        raise ValueError(
            f"{name} must be a real scalar (float, AutoDiffXd or Expression), got "
            f"{type(x).__name__} {x!r:.100}"
        )
    if isinstance(x, numbers.Real):
        if not is_number(x):  # NaN, inf, or an int beyond float range
            raise ValueError(f"{name} must be finite, got {x!r:.100}")
        return float(x)  # numpy scalars (np.float32, np.int64) and ints compute as floats
    check_finite(name, x)
    return x


def _positive(name, x):
    if type(x) is float and x > 0.0 and x - x == 0.0:  # the common case: a finite positive float
        return x
    if type(x) is AutoDiffXd and x.value() > 0.0 and math.isfinite(x.value()):
        return x
    x = _scalar(name, x)
    check_positive(name, x)
    return x


def _overflows(t):
    """True when the (float) value of t is not finite."""
    value = t if type(t) is float else numeric_value(t)
    return value is not None and not math.isfinite(value)


def _finite_result(function, result, **arguments):
    """``result``, unless it is a float array with a non-finite entry (inputs so large that the
    arithmetic overflows): then ``ValueError`` naming the arguments."""
    if (
        result.dtype != object
        and not math.isfinite(result.sum())
        and not np.all(np.isfinite(result))
    ):
        shown = ", ".join(f"{k}={v!r:.40}" for k, v in arguments.items())
        raise ValueError(f"{function}: {shown} are too large (the result overflows)")
    return result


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


def allen_transform(u: Scalar, v: Scalar, s: Scalar) -> np.ndarray:
    """Homogeneous transform base -> tip of one section in the Allen model, eq. 2.3.

    Args:
        u, v: bend angles about the base x and y axes [rad].
        s: arc length [m], > 0.
    Returns:
        4x4 array (float, or object dtype for AutoDiffXd / Expression).
    """
    u, v, s = _scalar("u", u), _scalar("v", v), _positive("s", s)
    t = u * u + v * v
    if _overflows(t):
        raise ValueError(
            f"allen_transform: u={u!r:.40}, v={v!r:.40} are too large (u^2 + v^2 overflows)"
        )
    zeta = _zeta_of_t(t)
    gamma = _gamma_of_t(t)
    cos_theta = 1.0 + gamma * t
    return _finite_result(
        "allen_transform",
        np.array(
            [
                [gamma * v * v + 1.0, -gamma * u * v, zeta * v, -gamma * s * v],
                [-gamma * u * v, gamma * u * u + 1.0, -zeta * u, gamma * s * u],
                [-zeta * v, zeta * u, cos_theta, zeta * s],
                [0.0, 0.0, 0.0, 1.0],
            ]
        ),
        u=u,
        v=v,
        s=s,
    )


def jones_transform(s: Scalar, kappa: Scalar, phi: Scalar) -> np.ndarray:
    """Homogeneous transform base -> tip of one section in the Jones model, eq. 2.2.

    The dissertation prints the rotation block of eq. 2.2 transposed (its end-frame z axis
    is then not the backbone tangent); this is the corrected form of Webster and Jones
    (2010), equal to ``allen_transform`` for converted parameters. Smooth as kappa -> 0.

    Args:
        s: arc length [m], > 0.
        kappa: curvature [1/m].
        phi: bending direction from the base x axis [rad].
    """
    s, kappa, phi = _positive("s", s), _scalar("kappa", kappa), _scalar("phi", phi)
    t = (s * kappa) * (s * kappa)
    if _overflows(t):
        raise ValueError(
            f"jones_transform: s={s!r:.40}, kappa={kappa!r:.40} are too large (the bend overflows)"
        )
    zeta = _zeta_of_t(t)
    gamma = _gamma_of_t(t)
    c_th = 1.0 + gamma * t  # cos(s kappa)
    s_th = s * kappa * zeta  # sin(s kappa)
    one_minus_c_over_kappa = -s * s * kappa * gamma  # (1 - cos(s kappa)) / kappa
    c_phi = np.cos(phi)
    s_phi = np.sin(phi)
    return _finite_result(
        "jones_transform",
        np.array(
            [
                [
                    c_phi * c_phi * (c_th - 1.0) + 1.0,
                    s_phi * c_phi * (c_th - 1.0),
                    c_phi * s_th,
                    c_phi * one_minus_c_over_kappa,
                ],
                [
                    s_phi * c_phi * (c_th - 1.0),
                    c_phi * c_phi * (1.0 - c_th) + c_th,
                    s_phi * s_th,
                    s_phi * one_minus_c_over_kappa,
                ],
                [-c_phi * s_th, -s_phi * s_th, c_th, s * zeta],
                [0.0, 0.0, 0.0, 1.0],
            ]
        ),
        s=s,
        kappa=kappa,
        phi=phi,
    )


def allen_to_jones(u: Scalar, v: Scalar, s: Scalar) -> tuple[Scalar, Scalar, Scalar]:
    """Allen (u, v, s) -> Jones (s, kappa, phi), Table 2.1.

    theta = sqrt(u^2 + v^2), kappa = theta / s [1/m], phi = atan2(-u, v) [rad] in (-pi, pi].
    phi is undefined for a straight section; it is then returned as 0.
    """
    u, v, s = _scalar("u", u), _scalar("v", v), _positive("s", s)
    theta = sqrt(u * u + v * v)
    kappa = theta / s
    _finite_result("allen_to_jones", np.array([kappa]), u=u, v=v, s=s)
    return s, kappa, np.arctan2(-u, v)


def jones_to_allen(s: Scalar, kappa: Scalar, phi: Scalar) -> tuple[Scalar, Scalar, Scalar]:
    """Jones (s, kappa, phi) -> Allen (u, v, s), Table 2.1: [u, v] = theta [-sin phi, cos phi]."""
    s, kappa, phi = _positive("s", s), _scalar("kappa", kappa), _scalar("phi", phi)
    theta = s * kappa
    _finite_result("jones_to_allen", np.array([theta]), s=s, kappa=kappa)
    return -theta * np.sin(phi), theta * np.cos(phi), s


def _rpr_joint_positions(s, theta, t, phi):
    """[phi, theta/2, chord, theta/2, -phi] with chord = s sin(theta/2) / (theta/2), t = theta^2."""
    chord = s * _zeta_of_t(t / 4.0)  # 2 sin(theta / 2) / kappa, -> s as kappa -> 0
    return np.array([phi, theta / 2.0, chord, theta / 2.0, -phi])


def jones_joint_positions(s: Scalar, kappa: Scalar, phi: Scalar) -> np.ndarray:
    """The 5 joint values of one section's Jones virtual chain (2.3.2): a URDF has no universal
    joint, so a constant-curvature arc is drawn as revolute z, revolute y, prismatic z,
    revolute y, revolute z.

    Returns [phi, theta/2, chord, theta/2, -phi] ([rad, rad, m, rad, rad]), theta = s kappa
    and chord = 2 sin(theta/2) / kappa (the straight distance base -> tip, = s in the limit
    kappa -> 0, evaluated by a series there). Rz(phi) Ry(theta/2) Tz(chord) Ry(theta/2) Rz(-phi)
    equals ``jones_transform(s, kappa, phi)`` (eq. 2.2 corrected). Scalar-generic.

    Args:
        s: arc length [m], > 0.
        kappa: curvature [1/m] (negative bends towards phi + pi).
        phi: bending direction from the base x axis [rad].
    """
    s, kappa, phi = _positive("s", s), _scalar("kappa", kappa), _scalar("phi", phi)
    theta = s * kappa
    t = theta * theta
    if _overflows(t):
        raise ValueError(
            f"jones_joint_positions: s={s!r:.40}, kappa={kappa!r:.40} are too large "
            "(the bend overflows)"
        )
    return _finite_result(
        "jones_joint_positions", _rpr_joint_positions(s, theta, t, phi), s=s, kappa=kappa, phi=phi
    )


def allen_to_jones_joint_positions(u: Scalar, v: Scalar, s: Scalar) -> np.ndarray:
    """``jones_joint_positions`` of the section with Allen parameters (u, v, s) (Table 2.1), so
    the Jones visual model and the Allen (physics) model share a state.

    theta = sqrt(u^2 + v^2), phi = atan2(-u, v) (0 for a straight section, where any phi draws
    the same arc). Returns [phi, theta/2, chord, theta/2, -phi] [rad, rad, m, rad, rad].
    """
    u, v, s = _scalar("u", u), _scalar("v", v), _positive("s", s)
    t = u * u + v * v
    if _overflows(t):
        raise ValueError(
            f"allen_to_jones_joint_positions: u={u!r:.40}, v={v!r:.40} are too large "
            "(u^2 + v^2 overflows)"
        )
    return _finite_result(
        "allen_to_jones_joint_positions",
        _rpr_joint_positions(s, sqrt(t), t, np.arctan2(-u, v)),
        u=u,
        v=v,
        s=s,
    )


def tendon_lengths(u: Scalar, v: Scalar, s: Scalar, d: Scalar) -> np.ndarray:
    """Lengths [m] of tendons 1, 2, 3 at 0, 120, 240 degrees and radius d [m], eq. 2.6-2.8."""
    u, v, s, d = _scalar("u", u), _scalar("v", v), _positive("s", s), _positive("d", d)
    dv, du = d * v, (SQRT3 / 2.0) * (d * u)  # products first: no overflow of d alone
    return _finite_result(
        "tendon_lengths",
        np.array(
            [
                s - dv,
                s + dv / 2.0 + du,
                s + dv / 2.0 - du,
            ]
        ),
        u=u,
        v=v,
        s=s,
        d=d,
    )


def tendon_jacobian(d: Scalar) -> np.ndarray:
    """3x3 Jacobian d(l1, l2, l3)/d(u, v, s) of eq. 2.6-2.8 [m/rad, m/rad, 1]."""
    d = _positive("d", d)
    return np.array(
        [
            [0.0, -d, 1.0],
            [(SQRT3 / 2.0) * d, d / 2.0, 1.0],
            [-(SQRT3 / 2.0) * d, d / 2.0, 1.0],
        ]
    )


def block_tendon_jacobian(offsets: Sequence[float]) -> np.ndarray:
    """Block-diagonal (3N, 3N) tendon Jacobian of N sections with tendon radii ``offsets`` [m]:
    the N sections' tendon lengths are this matrix times their stacked (u, v, s). ``offsets``
    is a non-empty list, tuple or 1-D array of numbers > 0."""
    try:
        flat = (
            isinstance(offsets, (str, bytes, dict, set))
            or not hasattr(offsets, "__len__")
            or np.ndim(offsets) != 1
        )
    except ValueError:  # ragged nesting
        flat = True
    if flat:
        raise ValueError(
            f"offsets must be a non-empty sequence of tendon radii d [m] > 0, got {offsets!r:.100}"
        )
    offsets = list(offsets)
    if not offsets:
        raise ValueError("offsets must be a non-empty sequence of tendon radii d [m] > 0, got none")
    J = np.zeros((3 * len(offsets), 3 * len(offsets)))
    for i, d in enumerate(offsets):
        if isinstance(d, (AutoDiffXd, Expression, Variable)):
            raise ValueError(
                f"offsets[{i}] must be a float tendon radius d [m] > 0, got {d!r:.100}"
            )
        J[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = tendon_jacobian(_positive(f"offsets[{i}]", d))
    return J


def _check_tendons(l, d):
    try:
        l = np.asarray(l)
    except ValueError:  # ragged nesting
        raise ValueError(f"l must be 3 tendon lengths [m], got {l!r:.100}") from None
    if l.shape != (3,):
        raise ValueError(f"l must have shape (3,), got {l.shape}")
    if l.dtype.kind not in "iufO":
        raise ValueError(f"l must be 3 real tendon lengths [m], got {l!r:.100}")
    d = _positive("d", d)
    return tuple(
        _scalar(f"l[{i}]", l[i]) for i in range(3)
    ), d  # Python floats: overflow is inf, silently


def _check_bend(function, u, v, s, d, l):
    """Tendon lengths asking for a bend theta > MAX_BEND belong to no section."""
    uv = numeric_value(u), numeric_value(v)
    if None in uv:  # symbolic
        return
    theta = math.hypot(*uv)  # on the values: no AutoDiffXd derivative of sqrt at 0, no overflow
    if not theta <= MAX_BEND:  # also NaN, inf (an overflow in u or v)
        shown = [round(numeric_value(x), 6) for x in l]
        raise ValueError(
            f"l = {shown} [m] at radius d = {numeric_value(d):.6g} m (tendon lengths) belong to "
            f"no constant-curvature section ({function}): they ask for a bend theta = "
            f"{theta:.4g} rad > {MAX_BEND:.4g} rad (2 pi, a self-overlapping arc)"
        )


def allen_from_tendons(l: ScalarVector, d: Scalar) -> tuple[Scalar, Scalar, Scalar]:
    """Allen (u, v, s) from three tendon lengths l [m] at radius d [m], Table 2.1 (2.1.1-2.1.3).

    The exact inverse of ``tendon_lengths`` on the configurations a section can take: s > 0
    (the mean tendon length) and a total bend theta = sqrt(u^2 + v^2) <= ``MAX_BEND`` (2 pi).
    Any other l (e.g. one tendon far longer than the others, which would need theta > 2 pi)
    raises ``ValueError`` naming l instead of returning a huge angle.
    """
    (l1, l2, l3), d = _check_tendons(l, d)
    s = (l1 + l2 + l3) / 3.0
    check_positive("l: the mean tendon length (arc length s)", s)
    u, v = (l2 - l3) / SQRT3 / d, (s - l1) / d
    _check_bend("allen_from_tendons", u, v, s, d, l)
    return u, v, s


def jones_from_tendons(
    l: ScalarVector, d: Scalar, n: Optional[int] = None
) -> tuple[Scalar, Scalar, Scalar]:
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
    result is then the exact inverse of ``tendon_lengths``. As in ``allen_from_tendons``, l
    asking for a bend s kappa > ``MAX_BEND`` (2 pi) raises ``ValueError``; ``n`` is None or an
    integer in [1, 10**9].
    """
    if n is not None:
        require_int("n (spacers)", n, 1, 10**9)
    (l1, l2, l3), d = _check_tendons(l, d)
    total = l1 + l2 + l3
    check_positive("l: the sum of the tendon lengths", total)
    _check_bend(
        "jones_from_tendons", (l2 - l3) / SQRT3 / d, (total / 3.0 - l1) / d, total / 3.0, d, l
    )
    # Sum of squared pairwise differences / 2, written so that it is never negative.
    r2 = ((l1 - l2) ** 2 + (l2 - l3) ** 2 + (l1 - l3) ** 2) / 2.0
    r = sqrt(r2)
    kappa = 2.0 * r / (d * total)
    if n is None:
        s = total / 3.0
    else:
        # n d total / r * sin(r / (3 n d)) = (total / 3) * zeta((r / (3 n d))^2)
        s = total / 3.0 * _zeta_of_t(r2 / (3.0 * n * d) ** 2)
    phi = np.arctan2(SQRT3 * (l2 + l3 - 2.0 * l1), 3.0 * (l2 - l3))
    return s, kappa, phi


def backbone_points(u: Scalar, v: Scalar, s: Scalar, n: int) -> np.ndarray:
    """(n, 3) points [m] along the constant-curvature arc, base (row 0) to tip (row n-1).

    A sub-arc of fraction f of the section has Allen parameters (f u, f v, f s); n is an integer
    in [2, ``MAX_POINTS``].
    """
    require_int("n", n, 2, MAX_POINTS)
    u, v, s = _scalar("u", u), _scalar("v", v), _positive("s", s)
    rows = [[0.0 * s, 0.0 * s, 0.0 * s]]
    for f in np.linspace(0.0, 1.0, int(n))[1:]:
        rows.append(list(allen_transform(f * u, f * v, f * s)[:3, 3]))
    return np.array(rows)


def _check_sections(q):
    try:
        q = np.asarray(q)
    except ValueError:  # ragged nesting
        raise ValueError(
            f"q must be an (N, 3) array of (u, v, s) per section, got {q!r:.100}"
        ) from None
    if q.ndim != 2 or q.shape[1] != 3 or q.shape[0] < 1:
        raise ValueError(f"q must be an (N, 3) array of (u, v, s) per section, got shape {q.shape}")
    return q


def section_transforms(q: SectionCoordinates) -> list[np.ndarray]:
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


def robot_backbone_points(q: SectionCoordinates, points_per_section: int = 20) -> np.ndarray:
    """(N * (points_per_section - 1) + 1, 3) backbone points [m] of a multi-section robot;
    ``points_per_section`` an integer in [2, ``MAX_POINTS``]."""
    require_int("points_per_section", points_per_section, 2, MAX_POINTS)
    q = _check_sections(q)
    points = [np.zeros(3)]
    base = np.eye(4)
    for i, (u, v, s) in enumerate(q):
        try:
            local = backbone_points(u, v, s, points_per_section)[1:]
        except ValueError as error:
            raise ValueError(f"section {i}: {error}") from None
        points.extend(base[:3, :3] @ p + base[:3, 3] for p in local)
        base = base @ allen_transform(u, v, s)
    return np.array(points)


__all__ = [
    "MAX_BEND",
    "MAX_POINTS",
    "allen_transform",
    "jones_transform",
    "allen_to_jones",
    "jones_to_allen",
    "jones_joint_positions",
    "allen_to_jones_joint_positions",
    "tendon_lengths",
    "tendon_jacobian",
    "block_tendon_jacobian",
    "allen_from_tendons",
    "jones_from_tendons",
    "backbone_points",
    "section_transforms",
    "robot_backbone_points",
]
