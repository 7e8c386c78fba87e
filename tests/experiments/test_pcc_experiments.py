"""Table 3.2 experiments: static equilibria and the dissertation's qualitative findings."""

import math

import numpy as np
import pytest

from continuum_drake.experiments.pcc_steps import (
    FIG_3_15,
    STEP_TIME,
    TABLE_3_2,
    StepTorques,
    experiment_model,
    experiment_torques,
    run_experiment,
)


@pytest.fixture(scope="module")
def runs():
    """Every experiment at full length (20 s; about 0.5 s of wall time each)."""
    out = {}
    for experiment in TABLE_3_2 + (FIG_3_15,):
        model, t, x, _ = run_experiment(experiment)
        out[experiment.slug] = (experiment, model, t, x[:, : model.nq])
    return out


def test_inputs_follow_table_3_2():
    model = experiment_model()
    tau = experiment_torques(model, TABLE_3_2[4])  # S-bend: -2 on proximal u, +1 on distal u
    np.testing.assert_allclose(tau.value(4.99), 0.0)
    np.testing.assert_allclose(tau.value(5.0), [-2, 0, -2, 0, 1, 0, 1, 0])
    dynamic = experiment_torques(model, TABLE_3_2[6])
    t = 6.1
    np.testing.assert_allclose(
        dynamic.value(t), [2 * math.sin(2 * t), 2 * math.cos(2 * t)] * 2 + [0, 1, 0, 1], atol=1e-12
    )
    with pytest.raises(ValueError, match="two-section"):
        experiment_torques(experiment_model(sections=experiment_model().sections[:1]), TABLE_3_2[0])
    with pytest.raises(ValueError, match="amplitude"):
        StepTorques(np.zeros(3), amplitude=np.zeros(2))


@pytest.mark.parametrize("slug", ["exp1", "exp2", "exp3", "exp4", "exp5", "exp6", "exp5_damped"])
def test_step_experiments_end_in_static_equilibrium(runs, slug):
    experiment, model, t, q = runs[slug]
    tau = experiment_torques(model, experiment).value(t[-1])
    # E(q) + G(q) = tau at the end of each step experiment.
    assert np.abs(model.static_residual(q[-1], tau)).max() < 1e-6
    assert np.abs(q[t < STEP_TIME]).max() < 1e-9  # hanging straight until the step


def test_experiment_1_reactionary_proximal_bend(runs):
    _, model, _, q = runs["exp1"]
    distal_u = q[-1, [4, 6]].sum()
    proximal_u = q[-1, [0, 2]].sum()
    assert distal_u > 1.0
    # The distal centre of mass swings off the axis; the proximal section bends back.
    assert proximal_u < -0.05 * distal_u


def test_experiments_2_and_3_are_the_same_response_about_u_and_v(runs):
    q2, q3 = runs["exp2"][3], runs["exp3"][3]
    np.testing.assert_allclose(q2[:, [0, 2, 4, 6]], q3[:, [1, 3, 5, 7]], atol=1e-6)


def test_experiment_4_proximal_bends_less_because_it_carries_the_distal_mass(runs):
    _, _, _, q = runs["exp4"]
    proximal, distal = q[-1, [1, 3]].sum(), q[-1, [5, 7]].sum()
    assert 0 < proximal < 0.5 * distal


def test_experiment_5_s_shape_with_nearly_constant_curvature_distal_section(runs):
    _, _, _, q5 = runs["exp5"]
    _, _, _, q1 = runs["exp1"]
    proximal, (d1, d2) = q5[-1, [0, 2]].sum(), q5[-1, [4, 6]]
    assert proximal < -0.5 and d1 + d2 > 0.5  # opposite bends: an S
    # Nearly constant curvature distally: the two joints agree within 10%, closer than in
    # experiment 1 where the distal section bends from a straight proximal section.
    assert abs(d1 - d2) / abs(d1 + d2) * 2 < 0.1
    assert abs(d1 - d2) < abs(q1[-1, 4] - q1[-1, 6])


def test_fig_3_15_more_damping_less_oscillation(runs):
    _, _, t, q = runs["exp5"]
    _, _, _, qd = runs["exp5_damped"]
    np.testing.assert_allclose(q[-1], qd[-1], atol=1e-6)  # same equilibrium
    overshoot = lambda x: np.abs(x[t > STEP_TIME] - x[-1]).max(axis=0)  # noqa: E731
    after = t > STEP_TIME + 0.2
    ripple = lambda x: np.abs(np.diff(np.sign(np.diff(x[after, 0])))).sum()  # noqa: E731
    assert overshoot(qd)[0] <= overshoot(q)[0]
    assert ripple(qd) <= ripple(q)


def test_experiment_7_proximal_tip_traces_a_closed_loop(runs):
    _, model, t, q = runs["exp7"]
    period = math.pi  # sin(2 t)
    late = t >= t[-1] - 2 * period
    tips = np.array([model.segment_transforms(qi)[1][:3, 3] for qi in q[late]])
    tl = t[late]
    one = tl >= tl[-1] - period
    loop = tips[one]
    # Closed: one period later the tip is back where it was (to 1 mm).
    back = np.array(
        [
            model.segment_transforms(q[np.argmin(np.abs(t - (ti - period)))])[1][:3, 3]
            for ti in tl[one]
        ]
    )
    assert np.abs(loop - back).max() < 1e-3
    # A loop, not a line: the x-y projection encloses area (shoelace formula).
    x, y = loop[:, 0], loop[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
    assert area > 0.01  # m^2 (about 0.05 here)
