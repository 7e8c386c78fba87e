"""``control.AdaptiveFeedforward`` (3.5, 5.2): its linear-in-parameters form is the model's own
Newton-Euler dynamics (Algorithm 1) of a robot with those masses and stiffnesses; on the
swept OctArm slave its estimates converge from a 30 % wrong start; a diverging estimate falls
back to the PD alone; its output is bounded and rate-limited; bad input is named."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from continuum_drake.control import AdaptiveFeedforward, section_scaled
from continuum_drake.control.reaction_cancelling import MAX_CORRECTION_FRACTION
from continuum_drake.control_settings import AdaptiveParams
from continuum_drake.errors import SimulationError
from continuum_drake.experiments.model_based_control import sweep_tracking
from continuum_drake.params import HANGING, OCTARM
from continuum_drake.pcc import PccModel
from continuum_drake.slave import MuscleParams


def test_the_regressor_is_the_newton_euler_dynamics_of_the_scaled_robot():
    model = PccModel(OCTARM, 2, extensible=True, gravity=HANGING)
    system = AdaptiveFeedforward(model, MuscleParams())
    rng = np.random.default_rng(1)
    N = model.num_sections
    for _ in range(3):
        q = model.rest_q + rng.normal(0.0, 0.4, model.nq) * (model.stiffness < 100)
        qd, qdd = rng.normal(0.0, 1.0, model.nq), rng.normal(0.0, 5.0, model.nq)
        a, b = rng.uniform(0.5, 2.0, N), rng.uniform(0.5, 2.0, N)
        Ms, hs, Es = system.section_terms(q, qd)
        regressed = sum(a[i] * (Ms[i] @ qdd + hs[i]) + b[i] * Es[i] for i in range(N))
        robot = model
        for i in range(N):
            robot = section_scaled(robot, i, a[i], b[i])
        # Algorithm 1 of the scaled robot; its dampers are the model's (not estimated).
        expected = robot.inverse_dynamics(q, qd, qdd) - model.damping_forces(qd)
        np.testing.assert_allclose(regressed, expected, rtol=1e-9, atol=1e-9)


def test_the_estimates_converge_from_a_30_percent_wrong_start():
    run = sweep_tracking("adaptive", duration=20.0, mass_scale=0.7, stiffness_scale=1.3)
    assert run["fallback"].max() == 0.0
    assert np.abs(run["masses"][0] / run["true_masses"] - 0.7).max() < 1e-9  # the wrong start
    assert run["mass_error"][-1].max() <= 0.1, run["mass_error"][-1]
    assert run["stiffness_error"][-1].max() <= 0.02, run["stiffness_error"][-1]


def test_a_diverging_estimate_falls_back_to_the_pd_alone():
    # The plant is 10 times stiffer than the controller's model: the stiffness estimate leaves
    # [min_scale, max_scale] and the correction returns to zero.
    run = sweep_tracking("adaptive", duration=6.0, mass_scale=1.0, stiffness_scale=0.1)
    assert run["fallback"][-1] == 1.0
    assert np.all(np.diff(run["fallback"]) >= 0)  # latched
    tripped = int(np.argmax(run["fallback"] > 0))
    assert np.abs(run["correction"][tripped - 1]).max() > 1.0  # it was correcting
    assert np.abs(run["correction"][-1]).max() == 0.0  # and has returned to the PD alone


def _alone(system, state, pressures, command, duration):
    builder = DiagramBuilder()
    builder.AddSystem(system)
    for name, value in (("state", state), ("pressures", pressures), ("command", command)):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(0), system.GetInputPort(name))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    return simulator


def test_the_correction_is_bounded_and_rate_limited():
    model = PccModel(OCTARM, 2, extensible=True, gravity=HANGING)
    muscles = MuscleParams(max_force=[6.0, 4.0, 2.5])  # weak muscles: the bound is reached
    system = AdaptiveFeedforward(model, muscles, rate=250.0)
    command = np.array([[2.5, -2.5, s.length] for s in model.sections]).ravel()
    # The arm hanging straight at rest pressures, its sections stretched by the weight below.
    q = model.rest_q.copy()
    q[model.s_index] -= model.gravity_forces(q)[model.s_index] / model.stiffness[model.s_index]
    assert np.abs(model.static_residual(q, np.zeros(model.nq))).max() < 1e-9
    state = np.concatenate([q, np.zeros(model.nq)])
    simulator = _alone(system, state, np.full(9, muscles.p_rest), command, 0.0)
    context = system.GetMyContextFromRoot(simulator.get_context())
    step = AdaptiveParams().max_step_fraction * muscles.p_max
    last = system.GetOutputPort("pressure_correction").Eval(context).copy()
    for k in range(1, 60):
        simulator.AdvanceTo(k / 250.0)
        now = system.GetOutputPort("pressure_correction").Eval(context).copy()
        assert np.abs(now - last).max() <= step + 1e-6
        assert np.abs(now).max() <= MAX_CORRECTION_FRACTION * muscles.p_max + 1e-6
        last = now
    bound = MAX_CORRECTION_FRACTION * muscles.p_max
    assert np.isclose(np.abs(last).max(), bound)  # the weight at a 2.5 rad bend, held at the bound
    assert system.GetOutputPort("fallback").Eval(context)[0] == 0.0


def test_it_converts_to_autodiff_and_agrees():
    model = PccModel(OCTARM[:2], 1, extensible=True, gravity=HANGING)
    system = AdaptiveFeedforward(model, MuscleParams())
    ad = system.ToAutoDiffXd()
    q, qd = model.rest_q + 0.1, 0.2 * np.ones(model.nq)
    theta = np.array([1.2, 0.8, 0.9, 1.1])
    command = np.array([0.3, -0.2, 0.19, 0.5, 0.1, 0.19])
    expected = system.feedforward(theta, command)
    got = ad.feedforward(np.array([AutoDiffXd(v) for v in theta]), command)
    np.testing.assert_allclose([v.value() for v in got], expected, rtol=1e-9, atol=1e-6)
    float_terms = system.section_terms(q, qd)
    ad_terms = ad.section_terms(
        np.array([AutoDiffXd(v) for v in q]), np.array([AutoDiffXd(v) for v in qd])
    )
    for mine, theirs in zip(float_terms, ad_terms):
        for x, y in zip(mine, theirs):
            np.testing.assert_allclose(np.vectorize(lambda v: v.value())(y), x, atol=1e-9)


def test_bad_input_is_named():
    model = PccModel(OCTARM, 2, extensible=True)
    with pytest.raises(ValueError, match="model"):
        AdaptiveFeedforward("octarm")
    with pytest.raises(ValueError, match="rate"):
        AdaptiveFeedforward(model, rate=0.0)
    with pytest.raises(ValueError, match="memory"):
        AdaptiveParams(memory=-1.0)
    with pytest.raises(ValueError, match="min_scale"):
        AdaptiveParams(min_scale=1.5)
    muscles = MuscleParams()
    state = np.concatenate([model.rest_q, np.zeros(model.nq)])
    state[3] = np.nan
    command = np.array([[0.0, 0.0, s.length] for s in model.sections]).ravel()
    with pytest.raises(SimulationError, match="'state'"):
        _alone(AdaptiveFeedforward(model, muscles), state, np.full(9, 3e5), command, 0.01)
