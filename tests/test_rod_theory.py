"""The PCC plant against continuum mechanics nobody here wrote: the exact elastica (scipy's
boundary-value solver), Euler-Bernoulli's frequencies and PyElastica's Cosserat rods; and the
identification of section parameters from logs."""

import math

import numpy as np
import pytest
from synthetic_log import multisine_log

from continuum_drake.experiments.rod_validation import (
    LOAD_CASES,
    SLENDER_ROD,
    SOFT_ROD,
    cantilever_errors,
    end_moment_tip,
    frequency_errors,
    observed_order,
    pcc_end_moment_error,
    rod_to_pcc_coordinates,
    simulate_pcc_step,
    simulate_pyelastica_step,
)
from continuum_drake.identification import identify_section_parameters
from continuum_drake.params import OCTARM, OCTARM_CH3
from continuum_drake.pcc import PccModel
from continuum_drake.rod_theory import (
    bending_stiffness,
    cantilever_frequencies,
    elastica_cantilever,
    pcc_static_shape,
    rod_section,
)


def test_bending_stiffness_and_a_rod_section_from_material_data():
    assert bending_stiffness(2.0, 0.5) == pytest.approx(8.0)
    section = rod_section(1.0, 0.01, 1e6, 1000.0, damping=0.1)
    EI = 1e6 * math.pi * 0.01**4 / 4
    assert section.k_u == section.k_v == pytest.approx(2 * EI)
    assert section.mass == pytest.approx(1000.0 * math.pi * 1e-4)
    assert section.b_u == section.b_v == 0.1 and section.d == 0.01
    # The section bends like the rod whatever the segment count: an end moment M turns it by
    # M L / EI.
    for n in (1, 2, 5):
        model = PccModel([section], n, gravity=(0, 0, 0))
        q = np.zeros(model.nq)
        q[model.v_index] = 0.01 / model.stiffness[model.v_index]
        assert model.section_bends(q)[0, 1] == pytest.approx(0.01 * 1.0 / EI)
    for call, name in (
        (lambda: bending_stiffness(-1, 1), "EI"),
        (lambda: bending_stiffness(1, 0), "length"),
        (lambda: rod_section(1, 0.01, float("nan"), 1000), "youngs_modulus"),
        (lambda: rod_section(1, 0.01, 1e6, 1000, damping=-1), "damping"),
        (lambda: cantilever_frequencies(1, 1, 1, modes=4), "modes"),
    ):
        with pytest.raises(ValueError, match=name):
            call()


def test_the_elastica_meets_small_deflection_beam_theory_and_rotates_with_its_load():
    EI, L = 2.0, 1.0
    w = 1e-4 * EI / L**3  # small loads: Euler-Bernoulli's closed forms hold
    weight = elastica_cantilever(EI, L, distributed=(w, 0, 0))
    assert weight.tip[0] == pytest.approx(w * L**4 / (8 * EI), rel=1e-3)
    P = 1e-4 * EI / L**2
    tip = elastica_cantilever(EI, L, tip_force=(0, P, 0))
    assert tip.tip[1] == pytest.approx(P * L**3 / (3 * EI), rel=1e-3)
    large = elastica_cantilever(EI, L, distributed=(6 * EI / L**3, 0, 0))
    np.testing.assert_allclose(np.linalg.norm(large.t, axis=1), 1.0, atol=1e-6)  # unit tangents
    c, s = math.cos(0.7), math.sin(0.7)
    turned = elastica_cantilever(EI, L, distributed=(6 * EI / L**3 * c, 6 * EI / L**3 * s, 0))
    np.testing.assert_allclose(
        turned.tip, [large.tip[0] * c, large.tip[0] * s, large.tip[2]], atol=1e-8
    )
    assert large.tip[0] == pytest.approx(0.5539, abs=1e-3)  # the large deflection of w L^3 / EI = 6


@pytest.mark.parametrize("case", LOAD_CASES, ids=[c.name for c in LOAD_CASES])
def test_midpoint_joints_converge_to_the_elastica_at_second_order_and_base_joints_at_first(case):
    segments = [4, 8, 16]
    midpoint, _ = cantilever_errors(SLENDER_ROD, case, "midpoint", segments)
    base, _ = cantilever_errors(SLENDER_ROD, case, "base", segments)
    assert np.all(observed_order(segments, midpoint) > 1.8)
    assert np.all(np.abs(observed_order(segments, base) - 1.0) < 0.15)
    assert midpoint[1] < 0.01  # 8 segments: within 1% of L
    assert np.all(midpoint < base / 4)


def test_bending_frequencies_converge_to_euler_bernoulli():
    segments = [8, 16, 32]
    midpoint = frequency_errors(SLENDER_ROD, "midpoint", segments)
    base = frequency_errors(SLENDER_ROD, "base", segments)
    assert np.abs(midpoint[1]).max() < 0.006  # 16 segments: three modes within 0.6%
    for mode in range(3):
        assert np.all(observed_order(segments, np.abs(midpoint[:, mode])) > 1.8)
        assert np.all(
            np.abs(observed_order(segments, np.abs(base[:, mode])) - 1.0) < 0.3
        )  # pre-asymptotic for mode 3


def test_end_moment_shape_is_the_arc_to_second_order():
    moment = SLENDER_ROD.EI / SLENDER_ROD.length
    errors = [pcc_end_moment_error(SLENDER_ROD, n, moment) for n in (4, 8, 16)]
    assert np.all(observed_order([4, 8, 16], errors) > 1.9)
    tip = end_moment_tip(SLENDER_ROD, moment)
    assert tip[0] == pytest.approx(1 - math.cos(1.0)) and tip[2] == pytest.approx(math.sin(1.0))


def test_static_solver_rejects_an_extensible_model_and_bad_forces():
    with pytest.raises(ValueError, match="non-extensible"):
        pcc_static_shape(PccModel(OCTARM, extensible=True))
    with pytest.raises(ValueError, match="tip_force"):
        pcc_static_shape(PccModel(OCTARM_CH3), tip_force=(1, 2))


@pytest.mark.slow
def test_pyelastica_and_the_midpoint_chain_agree_in_time_and_pyelastica_converges_towards_it():
    moment = SOFT_ROD.EI / SOFT_ROD.length
    t, pcc, _ = simulate_pcc_step(SOFT_ROD, 16, moment, 0.5)
    differences = []
    for elements in (20, 40):
        te, tips, _, _ = simulate_pyelastica_step(SOFT_ROD, elements, moment, 0.5)
        k = min(len(t), len(te))
        np.testing.assert_allclose(te[:k], t[:k], atol=1e-9)
        differences.append(np.abs(tips[:k] - pcc[:k]).max() / SOFT_ROD.length)
    assert differences[1] < differences[0] and differences[1] < 0.05
    t8, pcc8, _ = simulate_pcc_step(SOFT_ROD, 8, moment, 0.5)
    assert np.abs(pcc8 - pcc).max() / SOFT_ROD.length < 0.03  # the chain itself has converged to 3%


def _truth(section, scale):
    return dict(
        k_u=section.k_u,
        k_v=section.k_v,
        b_u=section.b_u,
        b_v=section.b_v,
        k_s=section.k_s,
        b_s=section.b_s,
        torque_scale=scale,
    )


def test_identification_recovers_known_parameters_from_a_noisy_log():
    model = PccModel(OCTARM_CH3)  # the hanging two-section model of Table 3.1
    times, q, tau = multisine_log(model)
    noisy = q + np.random.default_rng(1).normal(0.0, 1e-4, q.shape)  # 0.1 mrad of sensor noise
    result = identify_section_parameters(
        model, times, noisy, tau / 1.1, window=101
    )  # a torque scale of 1.1
    for section, fit in zip(model.sections, result.sections):
        truth = _truth(section, 1.1)
        for name, value in fit.values.items():
            assert value == pytest.approx(truth[name], rel=0.01), name
            assert fit.half_widths[name] < 0.01 * abs(truth[name])
    assert result.samples == len(times) - 100
    refit = PccModel(result.section_params(model))
    assert refit.stiffness == pytest.approx(model.stiffness, rel=0.01)


def test_identification_of_an_extensible_model_and_its_errors():
    model = PccModel(OCTARM, extensible=True, gravity=(0, 0, 0), joint_placement="midpoint")
    times, q, tau = multisine_log(model, duration=2.0)
    result = identify_section_parameters(model, times, q, tau, fit_torque_scale=False)
    for section, fit in zip(model.sections, result.sections):
        truth = _truth(section, 1.0)
        assert set(fit.values) == {"k_u", "k_v", "b_u", "b_v", "k_s", "b_s"}
        for name, value in fit.values.items():
            assert value == pytest.approx(truth[name], rel=1e-3), name
            low, high = fit.interval(name)
            assert low < value < high
    with pytest.raises(ValueError, match="does not excite"):
        identify_section_parameters(model, times, np.tile(model.default_q(), (len(times), 1)), tau)
    with pytest.raises(ValueError, match="shape"):
        identify_section_parameters(model, times, q[:, :3], tau)
    with pytest.raises(ValueError, match="window"):
        identify_section_parameters(model, times, q, tau, window=30)
    with pytest.raises(ValueError, match="parameters"):
        identify_section_parameters(model, times, q, tau, parameters=("stiffness",))
    with pytest.raises(ValueError, match="uniformly spaced"):
        identify_section_parameters(model, np.sqrt(times + 1.0), q, tau)


@pytest.mark.slow
def test_the_rigid_link_model_fitted_to_a_pyelastica_log_has_the_rods_stiffness():
    moment = SOFT_ROD.EI / SOFT_ROD.length
    times, _, _, directors = simulate_pyelastica_step(SOFT_ROD, 40, moment, 1.0, log_period=0.002)
    model = SOFT_ROD.model(8, "midpoint")
    q = rod_to_pcc_coordinates(model, directors)
    tau = np.zeros_like(q)
    tau[:, model.v_index] = moment  # an end moment loads every joint alike
    fit = identify_section_parameters(
        model, times, q, tau, fit_torque_scale=False, window=15, parameters=("k_v", "b_v")
    ).sections[0]
    assert fit.values["k_v"] == pytest.approx(
        bending_stiffness(SOFT_ROD.EI, SOFT_ROD.length), rel=0.05
    )
    low, high = fit.interval("b_v")
    assert low < 0 < high  # PyElastica's rod here is undamped
