"""``batch_smooth``: the maximum a posteriori trajectory of a ``PccKalmanFilter``'s model over a
whole sensor log, a nonlinear least squares over the whole trajectory (Gauss-Newton on scipy's
banded Cholesky): the accuracy reference the filter is measured against
(docs/estimation.md)."""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
import scipy.linalg

from continuum_drake.sensing.kalman import PccKalmanFilter
from continuum_drake.validation import require_instance, require_int, require_positive


@dataclass
class SensorLog:
    """What a filter was given, at each of its updates: ``times`` (N,) [s], one filter period
    apart, ``tau`` (N, nq) the actuators' generalized force [N m, N], and ``readings``
    {channel: (N, m)} the readings new at that update (NaN rows where none arrived)."""

    times: np.ndarray
    tau: np.ndarray
    readings: dict

    def __post_init__(self):
        self.times = np.asarray(self.times, dtype=float)
        self.tau = np.asarray(self.tau, dtype=float)
        n = len(self.times)
        if self.times.ndim != 1 or n < 2:
            raise ValueError(
                f"times must be a vector of at least 2 updates, got {self.times.shape}"
            )
        if self.tau.ndim != 2 or len(self.tau) != n:
            raise ValueError(f"tau must have one row per time ({n}), got {self.tau.shape}")
        for channel, values in self.readings.items():
            values = np.asarray(values, dtype=float)
            if values.ndim != 2 or len(values) != n:
                raise ValueError(
                    f"readings[{channel!r}] must have one row per time ({n}), got {values.shape}"
                )
            self.readings[channel] = values


@dataclass
class SmootherResult:
    """``batch_smooth``'s answer: ``x`` (N, 3 nq) the trajectory [q; qd; f], ``cost`` (half the
    sum of squared whitened residuals) and the ``initial_cost`` of its starting guess, the
    accepted ``linearised_steps`` and ``exact_steps``, the relative cost decrease of the last
    accepted step, and the count of ``residuals``."""

    x: np.ndarray
    cost: float
    initial_cost: float
    linearised_steps: int
    exact_steps: int
    last_relative_decrease: float
    residuals: int


class _Problem:
    """The whitened residuals of a trajectory of N updates (N x n unknowns, n = 3 nq): the
    prior's on x_0, each step's r_k = W (x_{k+1} - step(x_k)) and each reading's; their
    Jacobian blocks (the filter's linearisation, or exact by finite differences) and the
    block-tridiagonal normal equations they make."""

    def __init__(self, kalman: PccKalmanFilter, log: SensorLog, prior_x, prior_P):
        self.kalman, self.log = kalman, log
        self.N, self.n = len(log.times), kalman.n
        self.scratch = kalman.kinematics.scratch()
        self.prior_x = prior_x
        self.prior_W = np.linalg.inv(np.linalg.cholesky(prior_P))
        self.W = np.linalg.inv(np.linalg.cholesky(kalman.process_noise_covariance))
        self.readings = []  # per update: [(channel, whitening 1 / sigma)]
        for k in range(self.N):
            here = []
            for channel in kalman.channels:
                if channel in log.readings and np.all(np.isfinite(log.readings[channel][k])):
                    here.append((channel, 1.0 / np.sqrt(kalman.measurement_variances(channel))))
            self.readings.append(here)
        self.size = self.n * self.N + sum(len(w) for r in self.readings for _, w in r)
        self.whitened_readings = [self._whitened(k) for k in range(self.N)]
        self._no_gravity_stiffness = np.zeros((kalman.nq, kalman.nq))

    def _outputs(self, k: int, x: np.ndarray, linearised: bool):
        """(step(x) or None for the last update, the whitened readings' predictions, and with
        ``linearised`` F and the whitened H)."""
        kalman = self.kalman
        G = None if linearised else self._no_gravity_stiffness  # it enters F only
        lin = kalman.linearise(self.scratch, x, self.log.tau[k], G)
        step, F = kalman.transition(x, lin) if k < self.N - 1 else (None, None)
        predictions, H = [], []
        for channel, weight in self.readings[k]:
            predicted, jacobian = kalman.measure(channel, lin)
            predictions.append(weight * predicted)
            H.append(weight[:, None] * jacobian)
        predictions = np.concatenate(predictions) if predictions else np.zeros(0)
        H = np.vstack(H) if H else np.zeros((0, self.n))
        return step, predictions, F, H

    def _whitened(self, k: int) -> np.ndarray:
        values = [weight * self.log.readings[c][k] for c, weight in self.readings[k]]
        return np.concatenate(values) if values else np.zeros(0)

    def residuals(self, X: np.ndarray) -> np.ndarray:
        """All whitened residuals of the trajectory X (N, n)."""
        out = [self.prior_W @ (X[0] - self.prior_x)]
        measured = []
        for k in range(self.N):
            step, predictions, _, _ = self._outputs(k, X[k], linearised=False)
            if step is not None:
                out.append(self.W @ (X[k + 1] - step))
            measured.append(predictions - self.whitened_readings[k])
        return np.concatenate(out + measured)

    def cost(self, X: np.ndarray) -> float:
        """Half the sum of squared whitened residuals."""
        return 0.5 * float(np.sum(self.residuals(X) ** 2))

    def linearised(self, X: np.ndarray, exact: bool):
        """Per update k: (step residual r_k or None, d r_k / d x_k, reading residuals, their
        H). ``exact``: the blocks by forward differences of each update's own functions;
        otherwise the filter's linearisation (Coriolis' change, and the Jacobians' change
        times qdd, neglected)."""
        blocks = []
        for k in range(self.N):
            # Exact blocks need only the residuals, not the linearisation they replace.
            step, predictions, F, H = self._outputs(k, X[k], linearised=not exact)
            if exact:
                F, H = self._differences(k, X[k], step, predictions)
            r = None if step is None else self.W @ (X[k + 1] - step)
            B = None if step is None else -self.W @ F
            blocks.append((r, B, predictions - self.whitened_readings[k], H))
        return blocks

    def _differences(self, k, x, step, predictions):
        n = self.n
        scale = 1e-7 * np.maximum(1.0, np.abs(x))
        F = np.zeros((n, n)) if step is not None else None
        H = np.zeros((len(predictions), n))
        for i in range(n):
            dx = np.zeros(n)
            dx[i] = scale[i]
            step_i, predictions_i, _, _ = self._outputs(k, x + dx, linearised=False)
            if step is not None:
                F[:, i] = (step_i - step) / scale[i]
            H[:, i] = (predictions_i - predictions) / scale[i]
        return F, H

    def gauss_newton_step(self, X: np.ndarray, blocks) -> np.ndarray:
        """The Gauss-Newton step dX (N, n): the normal equations J^T J dX = -J^T r, block
        tridiagonal in time, by scipy's banded Cholesky (``solveh_banded``)."""
        n, N = self.n, self.N
        u = 2 * n - 1  # the upper bandwidth: a block and its right neighbour
        diagonal = np.zeros((N, n, n))
        upper = np.zeros((N - 1, n, n))  # the block (k, k + 1)
        gradient = np.zeros((N, n))
        r0 = self.prior_W @ (X[0] - self.prior_x)
        diagonal[0] += self.prior_W.T @ self.prior_W
        gradient[0] += self.prior_W.T @ r0
        WtW = self.W.T @ self.W
        for k, (r, B, e, H) in enumerate(blocks):
            diagonal[k] += H.T @ H
            gradient[k] += H.T @ e
            if r is not None:
                diagonal[k] += B.T @ B
                diagonal[k + 1] += WtW
                upper[k] = B.T @ self.W
                gradient[k] += B.T @ r
                gradient[k + 1] += self.W.T @ r
        banded = np.zeros((u + 1, N * n))
        i, j = np.triu_indices(n)
        for k in range(N):
            banded[u + i - j, k * n + j] = diagonal[k][i, j]
        i, j = np.indices((n, n))
        for k in range(N - 1):
            banded[u + i - (j + n), (k + 1) * n + j] = upper[k][i, j]
        step = scipy.linalg.solveh_banded(banded, -gradient.ravel(), check_finite=False)
        return step.reshape(N, n)


def batch_smooth(
    kalman: PccKalmanFilter,
    log: SensorLog,
    initial_guess: Optional[np.ndarray] = None,
    iterations: int = 20,
    exact_iterations: int = 3,
    tolerance: float = 1e-9,
    progress: Optional[Callable[[str], Any]] = None,
) -> SmootherResult:
    """The trajectory x_0..x_{N-1} = [q; qd; f] of ``kalman``'s model that best explains
    ``log`` as a whole: the least squares of the whitened residuals of the filter's initial
    prior, of every step of its model (semi-implicit, under the logged tau, with its process
    noise Q) and of every logged reading (with the filter's measurement variances), over the
    whole trajectory at once. Gauss-Newton with backtracking from ``initial_guess`` (N, 3 nq;
    default: the prior held): the filter's linearisation as the Jacobian until the cost's
    relative decrease is below ``tolerance`` (at most ``iterations``), then
    ``exact_iterations`` with finite-difference Jacobians, which reach the optimum the
    linearisation's neglected terms would shift. Each step solves the block-tridiagonal normal
    equations exactly (scipy's banded Cholesky). The same model and noise as the filter and
    every reading of past and future: the accuracy a recursive filter approaches."""
    require_instance("kalman", kalman, PccKalmanFilter)
    require_instance("log", log, SensorLog)
    require_int("iterations", iterations, 1, 10**6)
    require_int("exact_iterations", exact_iterations, 0, 10**6)
    require_positive("tolerance", tolerance)
    if log.tau.shape[1] != kalman.nq:
        raise ValueError(f"log.tau must have {kalman.nq} columns, got {log.tau.shape[1]}")
    if not np.all(np.isfinite(log.tau)):
        raise ValueError("log.tau must be finite")
    for channel, values in log.readings.items():
        if channel not in kalman.channels:
            raise ValueError(
                f"log.readings[{channel!r}] is no channel the filter fuses {kalman.channels}"
            )
        size = kalman.GetInputPort(channel).size()
        if values.shape[1] != size:
            raise ValueError(
                f"log.readings[{channel!r}] must have {size} columns, got {values.shape[1]}"
            )
    if not np.allclose(np.diff(log.times), kalman.h, rtol=1e-6, atol=1e-9):
        raise ValueError(f"log.times must be the filter's updates, {kalman.h:g} s apart")
    prior_x, prior_P = kalman.prior(kalman.CreateDefaultContext())
    problem = _Problem(kalman, log, prior_x, prior_P)
    shape = (problem.N, problem.n)
    X = np.tile(prior_x, (problem.N, 1)) if initial_guess is None else initial_guess
    X = np.array(X, dtype=float)
    if X.shape != shape:
        raise ValueError(f"initial_guess must have shape {shape}, got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("initial_guess must be finite")
    cost = initial_cost = problem.cost(X)
    if progress:
        progress(
            f"batch smoother: {problem.N} updates, {X.size} unknowns, {problem.size} "
            f"residuals, initial cost {cost:.6g}"
        )
    linearised_left, exact_left = iterations, exact_iterations
    steps = {"linearised": 0, "exact": 0}
    decrease = np.inf
    while linearised_left or exact_left:
        exact = linearised_left == 0
        kind = "exact" if exact else "linearised"
        if exact:
            exact_left -= 1
        else:
            linearised_left -= 1
        step = problem.gauss_newton_step(X, problem.linearised(X, exact))
        alpha, trial_cost = 1.0, np.inf
        for _ in range(12):  # backtracking
            trial_cost = problem.cost(X + alpha * step)
            if np.isfinite(trial_cost) and trial_cost < cost:
                break
            alpha *= 0.5
        improved = trial_cost < cost
        if progress:
            progress(f"batch smoother: {kind} step (x {alpha:g}), cost {min(cost, trial_cost):.6g}")
        if not improved:
            if exact:
                break
            linearised_left = 0  # the linearisation can do no better: go exact
            continue
        decrease = (cost - trial_cost) / max(cost, 1e-300)
        X, cost = X + alpha * step, trial_cost
        steps[kind] += 1
        if decrease < tolerance:
            if exact:
                break
            linearised_left = 0
    return SmootherResult(
        x=X,
        cost=cost,
        initial_cost=initial_cost,
        linearised_steps=steps["linearised"],
        exact_steps=steps["exact"],
        last_relative_decrease=float(decrease),
        residuals=problem.size,
    )


__all__ = ["SensorLog", "SmootherResult", "batch_smooth"]
