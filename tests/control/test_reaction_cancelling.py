"""``control.ReactionCancelling`` (3.5): with one segment per section its feed-forward holds the
proximal section exactly still against the distal sections' drive (checked with the model's own
Euler-Lagrange dynamics, an algorithm the controller does not use); on the OctArm slave it
cuts the proximal section's reaction to a distal step to a fifth or less; bad input is named."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator

from continuum_drake.control import ReactionCancelling
from continuum_drake.experiments.model_based_control import distal_step
from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel
from continuum_drake.slave import MuscleParams, SlaveControllerParams, muscle_actuation_map


def test_the_feedforward_holds_a_one_segment_section_exactly():
    model = PccModel(OCTARM, 1, extensible=True)
    muscles = MuscleParams()
    cancelling = ReactionCancelling(model, muscles)
    D, y0 = muscle_actuation_map(model, muscles)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = model.rest_q + rng.normal(0.0, 0.3, model.nq) * (model.stiffness < 100)
        qd = rng.normal(0.0, 1.0, model.nq)
        q[:3], qd[:3] = model.rest_q[:3], 0.0  # the held section at rest: its springs are idle
        x = np.concatenate([q, qd])
        pressures = muscles.p_rest + rng.uniform(-1e5, 1e5, 9)
        pressures[:3] = muscles.p_rest  # the held section's own controller is idle
        correction = cancelling.feedforward(x, pressures)
        assert np.all(correction[3:] == 0) and np.abs(correction[:3]).max() > 1.0
        nq = model.nq
        qdd = model.forward_dynamics(
            q, x[nq:], D @ (pressures + correction) + y0, method="euler_lagrange"
        )
        free = model.forward_dynamics(q, x[nq:], D @ pressures + y0, method="euler_lagrange")
        held = slice(0, 3)  # u, v, s of section 0
        assert np.abs(qdd[held]).max() < 1e-9 * np.abs(free[held]).max()


def test_the_proximal_reaction_to_a_distal_step_is_cut():
    without = distal_step("none")
    cancelled = distal_step("reaction_cancelling")
    ratio = cancelled["proximal_peak_rad"] / without["proximal_peak_rad"]
    assert ratio <= 0.2, ratio
    assert abs(cancelled["distal_final_rad"] - 1.0) < 1e-3  # the distal section still gets there


def test_it_converts_to_autodiff_and_agrees():
    model = PccModel(OCTARM[:2], 1, extensible=True)
    system = ReactionCancelling(model, MuscleParams())
    ad = system.ToAutoDiffXd()
    x = np.concatenate([model.rest_q + 0.1, 0.2 * np.ones(model.nq)])
    pressures = np.full(6, 3e5)
    float_result = system.feedforward(x, pressures)
    ad_result = ad.feedforward(
        np.array([AutoDiffXd(v) for v in x]), np.array([AutoDiffXd(v) for v in pressures])
    )
    np.testing.assert_allclose([v.value() for v in ad_result], float_result, rtol=1e-9, atol=1e-6)


def test_bad_input_is_named():
    model = PccModel(OCTARM, 1, extensible=True)
    system = ReactionCancelling(model, MuscleParams())
    context = system.CreateDefaultContext()
    system.GetInputPort("state").FixValue(context, np.full(2 * model.nq, np.nan))
    system.GetInputPort("pressures").FixValue(context, np.zeros(9))
    with pytest.raises(ValueError, match="input port 'state' is not finite"):
        Simulator(system, context).AdvanceTo(0.01)
    with pytest.raises(ValueError, match="section"):
        ReactionCancelling(model, MuscleParams(), section=2)  # the last has nothing beyond it
    with pytest.raises(ValueError, match="feedforward"):
        SlaveControllerParams(feedforward="psychic")
