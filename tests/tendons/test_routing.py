"""Tendon routing against independent references: MuJoCo's spatial tendons through sites, the
closed form of one constant-curvature section, the capstan law."""

import numpy as np
import pytest

from continuum_drake.params import OCTARM, SectionParams
from continuum_drake.pcc import PccModel
from continuum_drake.tendons import TendonGeometry, TendonRouting
from continuum_drake.tendons.statics import static_shape

mujoco = pytest.importorskip("mujoco")


@pytest.mark.parametrize("extensible", [False, True])
@pytest.mark.parametrize("placement", ["base", "midpoint"])
@pytest.mark.parametrize("tendons", [3, 4])
def test_lengths_and_forces_equal_mujoco_spatial_tendons(extensible, placement, tendons):
    from continuum_drake.multibody import to_mjcf
    from continuum_drake.pcc import multibody_projection

    model = PccModel(OCTARM, 3, extensible=extensible, gravity=(0, 0, 0), joint_placement=placement)
    geometry = TendonGeometry(model, TendonRouting(tendons_per_section=tendons, offset=0.02))
    mj = mujoco.MjModel.from_xml_string(to_mjcf(model, tendons=geometry))
    data = mujoco.MjData(mj)
    P, p0 = multibody_projection(model)
    rng = np.random.default_rng(tendons)
    for _ in range(3):
        q = model.rest_q + rng.normal(size=model.nq) * 0.15
        tensions = rng.uniform(0, 20, geometry.num_tendons)
        data.qpos[:], data.ctrl[:] = P @ q + p0, tensions
        mujoco.mj_forward(mj, data)
        out = geometry.evaluate(q, np.zeros(model.nq), tensions)
        np.testing.assert_allclose(out["lengths"], data.ten_length, atol=1e-13)
        # MuJoCo's generalized forces in its coordinates, mapped onto q by P^T (virtual work)
        np.testing.assert_allclose(out["generalized_force"], P.T @ data.qfrc_actuator, atol=1e-11)


def test_jacobian_is_the_lengths_derivative_and_gives_the_frictionless_force():
    model = PccModel(OCTARM, 3, extensible=True, gravity=(0, 0, 0), joint_placement="midpoint")
    geometry = TendonGeometry(model, TendonRouting(offset=0.02))
    q = model.rest_q + np.random.default_rng(0).normal(size=model.nq) * 0.2
    J = geometry.jacobian(q)
    h = 1e-6
    numeric = np.array(
        [
            (geometry.lengths(q + h * e) - geometry.lengths(q - h * e)) / (2 * h)
            for e in np.eye(model.nq)
        ]
    ).T
    np.testing.assert_allclose(J, numeric, atol=1e-8)
    t = np.linspace(1, 9, geometry.num_tendons)
    force = geometry.evaluate(q, np.zeros(model.nq), t)["generalized_force"]
    np.testing.assert_allclose(force, -J.T @ t, atol=1e-12)


def test_distal_tendons_bend_the_proximal_sections_and_not_the_reverse():
    model = PccModel(OCTARM[:2], 2, gravity=(0, 0, 0))
    geometry = TendonGeometry(model, TendonRouting(offset=0.02))
    q = model.rest_q + 0.1
    J = geometry.jacobian(q)
    proximal, distal = geometry.tendon_section == 0, geometry.tendon_section == 1
    half = model.nq // 2
    assert np.abs(J[distal][:, :half]).max() > 1e-3  # coupling through the proximal disks
    assert np.abs(J[proximal][:, half:]).max() == 0.0  # anchored before the distal section
    # their angles interleave: section 1's holes sit between section 0's
    np.testing.assert_allclose(
        np.sort(np.mod(geometry.angles, 2 * np.pi)), np.arange(6) * np.pi / 3, atol=1e-12
    )


def _one_section(segments):
    section = SectionParams(
        mass=0.05, length=0.4, radius=0.008, k_u=0.04, k_v=0.04, b_u=0.001, b_v=0.001, d=0.006
    )
    return PccModel([section], segments, gravity=(0, 0, 0))


def test_one_section_bends_as_the_closed_form_moment_tension_times_offset():
    """A constant-curvature section of bending stiffness K pulled by one tendon at offset r
    bends by theta = T r / K: the chain converges to it as its segments shorten."""
    offset, tension = 0.006, 1.0
    errors = []
    for segments in (2, 4, 8, 16):
        model = _one_section(segments)
        geometry = TendonGeometry(model, TendonRouting(tendons_per_section=1, offset=offset))
        q = static_shape(geometry, np.array([tension]))
        bend = model.section_bends(q)[0]
        K = model.sections[0].k_u / 2  # the section's stiffness (n joints of k n / 2 in series)
        closed_form = tension * offset / K
        # the tendon at angle 0 (+x) pulls the tip towards +x: a positive v bend
        assert abs(bend[0]) < 1e-9
        errors.append(abs(bend[1] - closed_form) / closed_form)
    assert errors[-1] < 0.01
    assert all(later < earlier for earlier, later in zip(errors, errors[1:]))


@pytest.mark.parametrize("sliding", [1.0, -1.0])
def test_friction_follows_the_capstan_law(sliding):
    """Pulled through a section bent by theta, the tension falls to exp(-mu theta) of the motor's
    at the anchor; released, it rises by exp(mu theta)."""
    mu, theta = 0.2, 1.2
    model = _one_section(32)
    geometry = TendonGeometry(
        model,
        TendonRouting(tendons_per_section=1, offset=0.006, friction=mu, friction_velocity=1e-6),
    )
    q = model.rest_q.copy()
    q[model.v_index] = theta / model.segments_per_section
    # the section straightening lets the tendon out; bending further draws it in (sliding > 0)
    qd = np.zeros(model.nq)
    qd[model.v_index] = sliding * 0.1
    out = geometry.evaluate(q, qd, np.array([5.0]))
    ratio = out["anchor_tensions"][0] / out["tensions"][0]
    # the chords' turning, summed hole by hole, is the section's bend (to 3e-4 at 32 segments)
    assert abs(np.log(ratio) + sliding * mu * theta) < 1e-3 * mu * theta
    # without friction the tension is the same all along
    frictionless = TendonGeometry(model, TendonRouting(tendons_per_section=1, offset=0.006))
    out = frictionless.evaluate(q, qd, np.array([5.0]))
    assert out["anchor_tensions"][0] == out["tensions"][0] == 5.0


def test_routing_rejects_bad_parameters_by_name():
    for kwargs, name in (
        ({"tendons_per_section": 0}, "tendons_per_section"),
        ({"offset": -0.01}, "offset"),
        ({"friction": -0.1}, "friction"),
        ({"stiffness": 0.0}, "stiffness"),
        ({"phase": float("nan")}, "phase"),
    ):
        with pytest.raises(ValueError, match=name):
            TendonRouting(**kwargs)
    with pytest.raises(ValueError, match="model"):
        TendonGeometry("octarm")
