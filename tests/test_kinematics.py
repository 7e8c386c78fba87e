"""Constant-curvature kinematics (Ch. 2.1): property tests over random configurations."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.symbolic import Expression, Variable

from continuum_drake.kinematics import (
    allen_from_tendons,
    allen_to_jones,
    allen_transform,
    backbone_points,
    jones_from_tendons,
    jones_to_allen,
    jones_transform,
    robot_backbone_points,
    section_transforms,
    tendon_jacobian,
    tendon_lengths,
)

# theta from exactly 0 through tiny values (series branch) up to pi.
thetas = st.one_of(
    st.just(0.0),
    st.floats(min_value=1e-9, max_value=1e-3),
    st.floats(min_value=1e-3, max_value=math.pi),
)
phis = st.floats(min_value=-math.pi, max_value=math.pi)
lengths = st.floats(min_value=0.01, max_value=1.0)
radii = st.floats(min_value=0.001, max_value=0.1)


def allen(theta, phi, s):
    return -theta * math.sin(phi), theta * math.cos(phi), s


@settings(max_examples=300, deadline=None)
@given(thetas, phis, lengths)
def test_allen_and_jones_transforms_agree(theta, phi, s):
    u, v, s = allen(theta, phi, s)
    H_allen = allen_transform(u, v, s)
    H_jones = jones_transform(*allen_to_jones(u, v, s))
    np.testing.assert_allclose(H_allen, H_jones, atol=1e-12)
    # Also the direct Jones parameters (no round trip through atan2).
    np.testing.assert_allclose(H_allen, jones_transform(s, theta / s, phi), atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(thetas, phis, lengths)
def test_transform_is_rigid_and_closed_form(theta, phi, s):
    u, v, s = allen(theta, phi, s)
    H = allen_transform(u, v, s)
    R = H[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    # Rotation by theta about the axis (u, v, 0) / theta: Rodrigues' formula.
    if theta > 0:
        k = np.array([u, v, 0.0]) / theta
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R_rodrigues = np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K
        np.testing.assert_allclose(R, R_rodrigues, atol=1e-12)
    # The tip lies on the circle of radius 1/kappa in the bending plane.
    if theta > 1e-3:
        r = s / theta
        centre = r * np.array([math.cos(phi), math.sin(phi), 0.0])
        assert np.linalg.norm(H[:3, 3] - centre) == pytest.approx(r, rel=1e-10)


@settings(max_examples=200, deadline=None)
@given(thetas, phis, lengths)
def test_end_frame_z_axis_is_backbone_tangent(theta, phi, s):
    u, v, s = allen(theta, phi, s)
    h = 1e-6
    # Tangent at the tip by central differences of the sub-arc tip position.
    f = lambda a: allen_transform(a * u, a * v, a * s)[:3, 3]  # noqa: E731
    tangent = (f(1.0 + h) - f(1.0 - h)) / (2 * h)
    tangent /= np.linalg.norm(tangent)
    np.testing.assert_allclose(allen_transform(u, v, s)[:3, 2], tangent, atol=1e-7)
    np.testing.assert_allclose(jones_transform(s, theta / s, phi)[:3, 2], tangent, atol=1e-7)


@settings(max_examples=300, deadline=None)
@given(thetas, phis, lengths)
def test_allen_jones_round_trips(theta, phi, s):
    u, v, s = allen(theta, phi, s)
    u2, v2, s2 = jones_to_allen(*allen_to_jones(u, v, s))
    np.testing.assert_allclose([u2, v2, s2], [u, v, s], atol=1e-12)
    s3, kappa, phi3 = allen_to_jones(*jones_to_allen(s, theta / s, phi))
    assert s3 == pytest.approx(s)
    assert kappa == pytest.approx(theta / s, abs=1e-12)
    if theta > 1e-6:
        assert math.cos(phi3 - phi) == pytest.approx(1.0, abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(thetas, phis, lengths, radii)
def test_tendon_map_and_inverse_are_exact(theta, phi, s, d):
    u, v, s = allen(theta, phi, s)
    l = tendon_lengths(u, v, s, d)
    np.testing.assert_allclose(allen_from_tendons(l, d), [u, v, s], atol=1e-12)
    np.testing.assert_allclose(tendon_jacobian(d) @ np.array([u, v, s]), l, atol=1e-15)
    # Each tendon is a parallel arc at its angle alpha: l = s - d theta cos(alpha - phi).
    for alpha, li in zip((0.0, 2 * math.pi / 3, 4 * math.pi / 3), l):
        assert li == pytest.approx(s - d * theta * math.cos(alpha - phi), abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(thetas, phis, lengths, radii)
def test_jones_from_tendons_has_tendon1_on_y(theta, phi, s, d):
    u, v, s = allen(theta, phi, s)
    s_j, kappa, phi_jones = jones_from_tendons(tendon_lengths(u, v, s, d), d)
    assert s_j == pytest.approx(s, rel=1e-12)
    assert kappa == pytest.approx(theta / s, abs=1e-9)
    if theta > 1e-6:
        # The 90 degree phase shift of Table 2.1: phi (tendon 1 on x) = phi_jones - pi/2.
        assert math.cos(phi_jones - math.pi / 2 - phi) == pytest.approx(1.0, abs=1e-8)


def test_jones_from_tendons_with_discrete_spacers():
    d, s, theta = 0.02, 0.2, 1.0
    l = tendon_lengths(*allen(theta, 0.3, s), d)
    s_inf = jones_from_tendons(l, d)[0]
    s_10 = jones_from_tendons(l, d, n=10)[0]
    r = 1.5 * d * theta  # sqrt(l1^2 + ... - l1 l3) for parallel arcs
    assert s_10 == pytest.approx(10 * d * 3 * s / r * math.sin(r / (30 * d)), rel=1e-12)
    assert s_10 < s_inf
    assert jones_from_tendons(l, d, n=10000)[0] == pytest.approx(s_inf, rel=1e-8)


@pytest.mark.parametrize("function", [allen_transform])
def test_autodiff_at_straight_configuration_matches_finite_differences(function):
    s = 0.19
    x = InitializeAutoDiff(np.array([0.0, 0.0, s])).ravel()
    H = function(*x)
    J = np.vstack([ExtractGradient(H[i, :]) for i in range(3)])  # 12 x 3 rows of [R|p]
    assert np.all(np.isfinite(J))
    h = 1e-7
    for k in range(3):
        dx = np.zeros(3)
        dx[k] = h
        fd = (
            allen_transform(*(np.array([0, 0, s]) + dx))
            - allen_transform(*(np.array([0, 0, s]) - dx))
        ) / (2 * h)
        np.testing.assert_allclose(J[:, k].reshape(3, 4), fd[:3, :], atol=1e-8)
    # Closed form: d p / d v = (s/2, 0, 0), d p / d u = (0, -s/2, 0) at the straight pose.
    dp = np.array([ExtractGradient(np.array([H[i, 3]])).ravel() for i in range(3)])
    np.testing.assert_allclose(dp, [[0, s / 2, 0], [-s / 2, 0, 0], [0, 0, 1]], atol=1e-15)


def test_jones_autodiff_at_zero_curvature():
    s = 0.2
    x = InitializeAutoDiff(np.array([s, 0.0, 0.7])).ravel()
    H = jones_transform(*x)
    dp_dkappa = np.array([ExtractGradient(np.array([H[i, 3]]))[0, 1] for i in range(3)])
    # x = cos(phi)(1 - cos(s k))/k -> cos(phi) s^2 / 2 per unit kappa at k = 0.
    np.testing.assert_allclose(
        dp_dkappa, [math.cos(0.7) * s**2 / 2, math.sin(0.7) * s**2 / 2, 0.0], atol=1e-15
    )


def test_series_branch_is_continuous_with_closed_form():
    # On both sides of the theta^2 = 1e-2 switch the transform is continuous to rounding.
    below = allen_transform(0.0, 0.1 - 1e-12, 0.2)
    above = allen_transform(0.0, 0.1 + 1e-12, 0.2)
    np.testing.assert_allclose(below, above, atol=1e-11)


def test_symbolic_transform_evaluates_like_float():
    u, v = Variable("u"), Variable("v")
    H = allen_transform(Expression(u), Expression(v), 0.2)
    for point in [(0.0, 0.0), (0.03, -0.04), (0.8, 1.1)]:
        env = {u: point[0], v: point[1]}
        value = np.array(
            [[h.Evaluate(env) if isinstance(h, Expression) else h for h in row] for row in H]
        )
        np.testing.assert_allclose(value, allen_transform(*point, 0.2), atol=1e-14)


def test_backbone_points_follow_the_arc():
    u, v, s = allen(1.2, 0.4, 0.3)
    pts = backbone_points(u, v, s, 21)
    assert pts.shape == (21, 3)
    np.testing.assert_allclose(pts[0], 0.0)
    np.testing.assert_allclose(pts[-1], allen_transform(u, v, s)[:3, 3], atol=1e-14)
    # Points are equally spaced chords of an arc: all chord lengths equal.
    chords = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    np.testing.assert_allclose(chords, chords[0], rtol=1e-10)
    assert chords.sum() < s < chords.sum() * 1.01


def test_section_transforms_compose():
    q = np.array([[0.2, -0.1, 0.19], [0.0, 0.0, 0.19], [-0.5, 0.9, 0.2]])
    T = section_transforms(q)
    assert len(T) == 3
    np.testing.assert_allclose(T[0], allen_transform(*q[0]))
    np.testing.assert_allclose(
        T[2], allen_transform(*q[0]) @ allen_transform(*q[1]) @ allen_transform(*q[2])
    )
    pts = robot_backbone_points(q, 10)
    assert pts.shape == (28, 3)
    np.testing.assert_allclose(pts[-1], T[2][:3, 3], atol=1e-14)
    np.testing.assert_allclose(pts[9], T[0][:3, 3], atol=1e-14)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: allen_transform(0.1, 0.2, 0.0), "s"),
        (lambda: allen_transform(0.1, 0.2, -1.0), "s"),
        (lambda: allen_transform(float("nan"), 0.2, 0.1), "u"),
        (lambda: allen_transform(0.1, float("inf"), 0.1), "v"),
        (lambda: jones_transform(0.0, 1.0, 0.0), "s"),
        (lambda: jones_transform(0.1, float("nan"), 0.0), "kappa"),
        (lambda: jones_transform(0.1, 1.0, float("inf")), "phi"),
        (lambda: allen_to_jones(0.1, 0.2, -0.1), "s"),
        (lambda: jones_to_allen(-0.1, 1.0, 0.0), "s"),
        (lambda: tendon_lengths(0.1, 0.2, 0.2, 0.0), "d"),
        (lambda: tendon_lengths(0.1, 0.2, 0.2, -0.01), "d"),
        (lambda: tendon_lengths(0.1, 0.2, 0.0, 0.01), "s"),
        (lambda: tendon_jacobian(0.0), "d"),
        (lambda: allen_from_tendons([0.1, 0.1, 0.1], 0.0), "d"),
        (lambda: allen_from_tendons([0.1, float("nan"), 0.1], 0.01), "l"),
        (lambda: allen_from_tendons([0.1, 0.1], 0.01), "l"),
        (lambda: allen_from_tendons([-0.1, -0.1, -0.1], 0.01), "arc length s"),
        (lambda: jones_from_tendons([0.1, 0.1, 0.1], -1.0), "d"),
        (lambda: jones_from_tendons([0.1, 0.1, 0.1], 0.01, n=0), "n"),
        (lambda: backbone_points(0.1, 0.1, 0.1, 1), "n"),
        (lambda: backbone_points(0.1, 0.1, 0.0, 5), "s"),
        (lambda: section_transforms(np.zeros((2, 2))), "q"),
        (lambda: section_transforms([[0.1, 0.1, 0.1], [0.0, 0.0, -0.2]]), "section 1"),
    ],
)
def test_bad_input_raises_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=name):
        call()
