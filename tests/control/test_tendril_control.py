"""The model-based controllers on the Tendril's tendon tensions (TensionInputs)."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from continuum_drake.control import AdaptiveFeedforward, ReactionCancelling
from continuum_drake.control.actuator_inputs import MuscleInputs, section_projection
from continuum_drake.experiments.model_based_control import (
    tendril_distal_step,
    tendril_sweep_estimates,
)
from continuum_drake.tendons import TendonGeometry, TendrilConfig, TensionInputs

CONFIG = TendrilConfig()
MODEL = CONFIG.model()
INPUTS = TensionInputs(TendonGeometry(MODEL, CONFIG.routing), 0.5, 40.0)


def test_a_tension_correction_pulls_only_and_matches_bounded_least_squares():
    """TensionInputs.correction (nnls) against scipy's bounded least squares on the same section
    moments: the same residual, every tension change >= 0, only the held section's tendons."""
    rng = np.random.default_rng(0)
    joints = np.flatnonzero(np.any(MODEL.bend_map[:2] != 0, axis=0))  # section 0's joints
    own = INPUTS.section_inputs[0]
    for _ in range(5):
        q = MODEL.constant_curvature(rng.uniform(-0.5, 0.5, 6))
        x = np.concatenate([q, rng.normal(0, 0.2, MODEL.nq)])
        u = rng.uniform(0.5, 5.0, INPUTS.size)
        tau = rng.normal(0, 0.01, MODEL.nq)
        du = INPUTS.correction(x, u, tau, joints, own)
        assert np.all(du >= 0) and np.all(du[np.setdiff1d(np.arange(INPUTS.size), own)] == 0)
        P = section_projection(MODEL, joints)
        F = P @ INPUTS.force_map(x, u)[np.ix_(joints, own)]
        reference = lsq_linear(F, P @ tau[joints], bounds=(0, np.inf)).x
        np.testing.assert_allclose(
            np.linalg.norm(F @ du[own] - P @ tau[joints]),
            np.linalg.norm(F @ reference - P @ tau[joints]),
            atol=1e-9,
        )


def test_the_muscle_correction_is_the_section_torque_through_the_muscles():
    """MuscleInputs.correction equals J^-T pinv(S_p) tau / c_p, the OctArm's earlier closed
    form, for a section."""
    from continuum_drake.kinematics import block_tendon_jacobian
    from continuum_drake.params import OCTARM
    from continuum_drake.pcc import PccModel
    from continuum_drake.slave import MuscleParams, section_force_map

    model = PccModel(OCTARM, 2, extensible=True)
    muscles = MuscleParams()
    inputs = MuscleInputs(model, muscles)
    S = section_force_map(model)
    joints = np.flatnonzero(np.any(S[:, :3] != 0, axis=1))
    tau = np.random.default_rng(1).normal(0, 1, model.nq)
    J = block_tendon_jacobian([s.d for s in model.sections])[:3, :3]
    expected = np.linalg.inv(J.T) @ np.linalg.pinv(S[joints][:, :3]) @ tau[joints]
    expected /= muscles.force_per_pressure(0)
    du = inputs.correction(np.zeros(2 * model.nq), inputs.rest, tau, joints, np.arange(3))
    np.testing.assert_allclose(du[:3], expected, rtol=1e-9)
    assert np.all(du[3:] == 0)


def test_the_tendril_reaction_to_a_distal_step_is_cut():
    """Experiment 1 on the Tendril: the proximal section's peak deviation with
    ReactionCancelling on its tendons is under 0.3 of the TendonController's alone."""
    without = tendril_distal_step("pd", duration=1.5)
    cancelled = tendril_distal_step("reaction_cancelling", duration=1.5)
    assert cancelled["proximal_peak_rad"] < 0.3 * without["proximal_peak_rad"]
    assert cancelled["distal_final_rad"] == pytest.approx(without["distal_final_rad"], abs=0.02)
    assert np.all(cancelled["tensions"] >= CONFIG.controller.pretension - 1e-9)
    assert np.all(cancelled["tensions"] <= CONFIG.controller.max_tension + 1e-9)


@pytest.mark.slow
def test_the_tendril_adaptive_estimates_converge_and_noise_falls_back():
    """From a 30 % light start, the sweep's estimated masses come within 0.15 of the plant's
    in 20 s (stiffnesses within 0.06) on the plant's state; on the state the noisy tendons
    give, the estimate diverges and latches the fallback (the TendonController alone)."""
    run = tendril_sweep_estimates(20.0)
    assert run["mass_error"][-1].max() < 0.15 and run["stiffness_error"][-1].max() < 0.06
    assert run["fallback"].max() == 0.0
    noisy = tendril_sweep_estimates(5.0, condition="sensor_noise")
    assert noisy["fallback"][-1] == 1.0


def test_the_tendril_feedforwards_output_tensions_and_name_their_ports():
    cancelling = ReactionCancelling(MODEL, INPUTS)
    adaptive = AdaptiveFeedforward(MODEL, INPUTS, params=CONFIG.adaptive)
    for system in (cancelling, adaptive):
        assert system.HasInputPort("tensions") and system.HasOutputPort("tension_correction")
        assert system.GetOutputPort("tension_correction").size() == INPUTS.size
    assert adaptive.GetInputPort("command").size() == 2 * MODEL.num_sections
    other = TendrilConfig().model()
    with pytest.raises(ValueError, match="same PccModel"):
        ReactionCancelling(other, INPUTS)
    with pytest.raises(ValueError, match="actuators must be"):
        AdaptiveFeedforward(MODEL, "tendons")


def test_the_tension_correction_is_bounded_rate_limited_and_never_negative():
    """A violent state (every joint at 30 rad/s): the reaction-cancelling tensions rise at most
    max_step per update, stay within [0, MAX_CORRECTION_FRACTION x range] and hold there."""
    from pydrake.systems.analysis import Simulator

    from continuum_drake.control.reaction_cancelling import MAX_CORRECTION_FRACTION

    system = ReactionCancelling(MODEL, INPUTS, rate=250.0)
    context = system.CreateDefaultContext()
    q = MODEL.constant_curvature(np.array([0.3, -0.2, 1.0, 0.8, -1.2, 0.9]))
    system.GetInputPort("state").FixValue(context, np.concatenate([q, np.full(MODEL.nq, 30.0)]))
    system.GetInputPort("tensions").FixValue(context, np.full(INPUTS.size, 5.0))
    simulator = Simulator(system, context)
    bound = MAX_CORRECTION_FRACTION * (INPUTS.upper - INPUTS.lower)
    last = np.zeros(INPUTS.size)
    for k in range(1, 40):
        simulator.AdvanceTo(k / 250.0)
        now = system.GetOutputPort("tension_correction").Eval(context).copy()
        assert np.all(now >= 0.0) and np.all(now <= bound + 1e-9)
        assert np.abs(now - last).max() <= system.max_step + 1e-9
        last = now
    assert np.isclose(last.max(), bound)  # held at the bound


def test_the_tension_feedforwards_refuse_autodiff_by_name():
    """TensionInputs' force is a compiled kernel: converting a feed-forward on them says so."""
    for system in (ReactionCancelling(MODEL, INPUTS), AdaptiveFeedforward(MODEL, INPUTS)):
        with pytest.raises(ValueError, match="float only"):
            system.ToAutoDiffXd()


def test_kmf_path_runs_name_a_condition_they_cannot_have():
    from continuum_drake.experiments.model_based_control import (
        kmf_path_tracking,
        tendril_kmf_path_tracking,
    )

    with pytest.raises(ValueError, match="condition"):
        tendril_kmf_path_tracking("circle", 10.0, condition="model_error")  # KMF has no model
    with pytest.raises(ValueError, match="condition"):
        kmf_path_tracking("line", duration=10.0, condition="model_error")
