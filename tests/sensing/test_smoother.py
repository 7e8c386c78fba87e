"""The batch smoother (``sensing.batch_smooth``): the least squares over a whole logged run of
experiment 7, checked against scipy's own nonlinear least squares and against the truth."""

import numpy as np
import pytest
import scipy.optimize

from continuum_drake.experiments.estimation_tracking import EstimationStudy, tracking_run
from continuum_drake.sensing import PccKalmanFilter, SensorLog, batch_smooth
from continuum_drake.sensing.smoother import _Problem


@pytest.fixture(scope="module")
def logged_run():
    """Experiment 7 stepped at t = 0 and logged for 0.2 s (51 filter updates)."""
    study = EstimationStudy(experiments=[7], duration=0.2, step_time=0.0)
    model = study.models()["plant_model"]
    run = tracking_run(study, 7, model, sensor_log=True)
    kalman = PccKalmanFilter(model, study.sensors, study.kalman)
    return run, kalman, batch_smooth(kalman, run["sensor_log"], initial_guess=run["filter_x"])


def test_the_smoother_is_more_accurate_than_the_filter_on_the_same_log(logged_run):
    run, kalman, result = logged_run
    nq, truth = kalman.nq, run["filter_truth"]

    def rms(x):
        return np.sqrt(np.mean((x[:, :nq] - truth[:, :nq]) ** 2))

    assert result.cost < 0.01 * result.initial_cost, result.cost
    assert result.exact_steps >= 1
    assert rms(result.x) < 0.5 * rms(run["filter_x"]), (rms(result.x), rms(run["filter_x"]))


def test_scipy_least_squares_cannot_improve_the_smoothers_answer(logged_run):
    """scipy's trust-region least squares with its own finite-difference Jacobian (over the
    problem's sparsity), started at the smoother's answer: the answer is its optimum."""
    run, kalman, result = logged_run
    prior_x, prior_P = kalman.prior(kalman.CreateDefaultContext())
    problem = _Problem(kalman, run["sensor_log"], prior_x, prior_P)
    N, n = result.x.shape
    blocks = [(0, 0)] + [(k + 1, c) for k in range(N - 1) for c in (k, k + 1)]
    rows = problem.size
    pattern = np.zeros((rows, N * n), dtype=bool)
    for k, c in blocks:  # the prior's and each step's residuals
        pattern[k * n : (k + 1) * n, c * n : (c + 1) * n] = True
    r0 = N * n
    for k, here in enumerate(problem.readings):
        m = sum(len(w) for _, w in here)
        pattern[r0 : r0 + m, k * n : (k + 1) * n] = True
        r0 += m
    answer = scipy.optimize.least_squares(
        lambda flat: problem.residuals(flat.reshape(N, n)),
        result.x.ravel(),
        jac="2-point",
        jac_sparsity=pattern,
        method="trf",
        x_scale="jac",
        max_nfev=3,
    )
    assert answer.cost > result.cost * (1 - 1e-6), (answer.cost, result.cost)
    assert abs(problem.cost(result.x) - result.cost) < 1e-9 * result.cost


def test_the_smoother_names_what_is_wrong_with_its_log(logged_run):
    run, kalman, _ = logged_run
    log = run["sensor_log"]
    with pytest.raises(ValueError, match="tau must have one row per time"):
        SensorLog(log.times, log.tau[:-1], log.readings)
    with pytest.raises(ValueError, match="log.times must be the filter's updates"):
        batch_smooth(kalman, SensorLog(2 * log.times, log.tau, log.readings))
    with pytest.raises(ValueError, match="initial_guess must have shape"):
        batch_smooth(kalman, log, initial_guess=run["filter_x"][:-1])
    with pytest.raises(ValueError, match="exact_iterations"):
        batch_smooth(kalman, log, exact_iterations=-1)
