"""``PredictiveController``: model predictive control of the OctArm's muscle pressures (5.2) on
the PCC dynamics linearised at every update, a convex QP solved by OSQP or Clarabel through
Drake's ``MathematicalProgram``, with the PD's pressures as the fallback (docs/control.md)."""

import time

import numpy as np
import scipy.linalg
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    OsqpSolver,
    SolverOptions,
)
from pydrake.systems.framework import BasicVector, LeafSystem

from continuum_drake.errors import system_error
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.compiled import CompiledPccDynamics
from continuum_drake.pcc.loads import tip_jacobian
from continuum_drake.pcc.model import MAX_MAGNITUDE
from continuum_drake.slave import MpcParams, MuscleParams, muscle_actuation_map

LINEARISATION_STEP = 1e-6
"""Forward-difference step of the state Jacobian [rad, m, rad/s, m/s]."""


def linearised_dynamics(
    compiled: CompiledPccDynamics, D: np.ndarray, y0: np.ndarray, x: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, f) of x' = f(x, u) at (x, u): A = df/dx (2nq, 2nq) by forward differences of the
    compiled dynamics, B = df/du (2nq, 3N) = [0; M^-1 D] exactly, f = f(x, u); the muscles give
    tau = D u + y0 for pressures u [Pa] (eq. 3.32)."""
    n = compiled.model.nq
    tau = D @ u + y0
    f = compiled.derivatives(x, tau)
    A = np.empty((2 * n, 2 * n))
    for j in range(2 * n):
        shifted = x.copy()
        shifted[j] += LINEARISATION_STEP
        A[:, j] = (compiled.derivatives(shifted, tau) - f) / LINEARISATION_STEP
    M, _ = compiled.mass_and_bias(x[:n], x[n:])
    B = np.vstack([np.zeros((n, D.shape[1])), np.linalg.solve(M, D)])
    return A, B, f


def discretised(
    A: np.ndarray, B: np.ndarray, f: np.ndarray, step: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ad, Bd, cd): the exact zero-order-hold step of dx' = A dx + B du + f over ``step`` [s]
    (the matrix exponential of the augmented system), dx_{k+1} = Ad dx_k + Bd du_k + cd."""
    nx, nu = B.shape
    augmented = np.zeros((nx + nu + 1, nx + nu + 1))
    augmented[:nx, :nx] = A
    augmented[:nx, nx : nx + nu] = B
    augmented[:nx, -1] = f
    E = scipy.linalg.expm(augmented * step)
    return E[:nx, :nx], E[:nx, nx : nx + nu], E[:nx, -1]


def move_lengths(horizon: int, moves: int) -> list[int]:
    """Steps each of ``moves`` pressure vectors is held over a ``horizon``: 1, 2, 4, ..., the
    last to the end (e.g. 10 steps, 3 moves: 1, 2, 7)."""
    lengths, used = [], 0
    for k in range(moves - 1):
        n = min(2**k, horizon - used - (moves - 1 - k))
        lengths.append(n)
        used += n
    lengths.append(horizon - used)
    return lengths


class PredictiveController(LeafSystem):
    """Model predictive control of the muscle pressures to the held command.

    .. pydrake_system::

        name: PredictiveController
        input_ports:
        - state
        - command
        - fallback_pressures
        output_ports:
        - pressures
        - solve_time
        - fallback

    Every 1/rate s, from ``state`` [q; qd] (2 nq; the loop's sensing), the applied pressures
    u_prev and the ``command`` (3N, (U, V, s) per section, the slave controller's held command):
    the model's dynamics linearised at (x, u_prev) and held over ``step`` [s] (the matrix
    exponential), a horizon of ``horizon`` pressure vectors U, and the QP
    min sum_k w_k |W (y_k - r)|^2 + e sum_k |(u_k - u_ref) / p_max|^2 subject to
    0 <= u_k <= p_max and |u_k - u_(k-1)| <= max_pressure_rate x (1/rate for k = 0, step after),
    y the section bends (target "section", W: bend_weight, axial_weight / L) or the tip
    position (target "tip", linearised; W: tip_weight), r the command's, w_k 1 and
    terminal_weight at the last step, u_ref the pressures that hold the command statically
    (least squares). The QP is solved by OSQP or Clarabel (``MathematicalProgram``, built once,
    its coefficients updated). Its first input is applied. When the solve fails (not optimal,
    the iteration limit) or exceeds ``deadline``, ``fallback_pressures`` (the PD's) are applied
    instead, within the same box and rate limit. Outputs (held between updates): ``pressures``
    (3N) [Pa]; ``solve_time`` (1) [s] of the last solve (wall clock); ``fallback`` (1): 1.0 when
    the last update used the fallback. float only (an optimiser is not differentiated). A
    non-finite or huge input raises ``SimulationError`` naming the port."""

    def __init__(
        self,
        model: PccModel,
        muscles: MuscleParams = MuscleParams(),
        rate: float = 250.0,
        params: MpcParams = MpcParams(),
    ):
        LeafSystem.__init__(self)
        if not isinstance(model, PccModel) or not model.extensible:
            raise ValueError("PredictiveController needs an extensible PccModel (the OctArm's)")
        if not isinstance(params, MpcParams):
            raise ValueError(f"params must be MpcParams, got {type(params).__name__}")
        if not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"rate must be a positive number [Hz], got {rate!r}")
        self.model, self.muscles, self.rate, self.params = model, muscles, float(rate), params
        N, nq = model.num_sections, model.nq
        self._compiled = CompiledPccDynamics(model)
        self._D, self._y0 = muscle_actuation_map(model, muscles)
        self._hold = np.linalg.pinv(self._D)  # u_ref = pinv(D) (E + G - y0)
        p_max, H, nu = muscles.p_max, params.horizon, 3 * N
        self._p_max, self._nu = p_max, nu
        lengths = move_lengths(H, params.moves)
        self._expand = np.kron(
            np.repeat(np.eye(len(lengths)), lengths, axis=0), np.eye(nu)
        )  # (H nu, moves nu): the pressures of every step from the moves'
        nm = len(lengths) * nu
        # The tracked outputs: section bends (3N rows of q) weighted by W.
        bend_map = model.bend_map
        weights = np.tile([params.bend_weight, params.bend_weight, 0.0], N)
        for i, sec in enumerate(model.sections):
            weights[3 * i + 2] = params.axial_weight / sec.length**2
        self._section_rows = np.sqrt(weights)[:, None] * np.hstack(
            [bend_map, np.zeros_like(bend_map)]
        )
        self._section_sqrt_weights = np.sqrt(weights)
        # The QP in normalised pressures (u / p_max): built once, coefficients updated.
        prog = MathematicalProgram()
        U = prog.NewContinuousVariables(nm, "u")
        self._cost = prog.AddQuadraticCost(np.eye(nm), np.zeros(nm), U, is_convex=True)
        prog.AddBoundingBoxConstraint(0.0, 1.0, U)
        difference = np.eye(nm) - np.eye(nm, k=-nu)
        self._rate_limit = prog.AddLinearConstraint(difference, -np.ones(nm), np.ones(nm), U)
        self._prog, self._U = prog, U
        first = params.max_pressure_rate / self.rate / p_max
        later = params.max_pressure_rate * params.step / p_max
        self._rate_bound = np.concatenate([np.full(nu, first), np.full(nm - nu, later)])
        self._solver = OsqpSolver() if params.solver == "osqp" else ClarabelSolver()
        self._options = SolverOptions()
        if params.solver == "osqp":
            self._options.SetOption(OsqpSolver.id(), "max_iter", params.max_iterations)
            self._options.SetOption(OsqpSolver.id(), "eps_abs", 1e-6)
            self._options.SetOption(OsqpSolver.id(), "eps_rel", 1e-6)
            self._options.SetOption(OsqpSolver.id(), "verbose", 0)
            self._options.SetOption(OsqpSolver.id(), "polishing", 0)
        else:
            self._options.SetOption(ClarabelSolver.id(), "max_iter", params.max_iterations)
        self._state = self.DeclareVectorInputPort("state", 2 * nq)
        self._command = self.DeclareVectorInputPort("command", 3 * N)
        self._fallback = self.DeclareVectorInputPort("fallback_pressures", 3 * N)
        initial = np.concatenate([np.full(nu, muscles.p_rest), [0.0, 0.0]])
        self.mpc_state = self.DeclareDiscreteState(BasicVector(initial))
        """Discrete state: [pressures (3N) [Pa], last solve time [s], fallback flag]."""
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.rate, 0.0, self._update)
        for name, rows in (
            ("pressures", slice(0, nu)),
            ("solve_time", slice(nu, nu + 1)),
            ("fallback", slice(nu + 1, nu + 2)),
        ):
            self.DeclareVectorOutputPort(
                name,
                rows.stop - rows.start,
                lambda context, output, rows=rows: output.SetFromVector(
                    context.get_discrete_state(self.mpc_state).get_value()[rows]
                ),
                prerequisites_of_calc={self.xd_ticket()},
            )

    def holding_pressures(self, command: np.ndarray) -> np.ndarray:
        """The pressures (3N) [Pa] whose muscle forces best hold the command's constant-
        curvature shape at rest (least squares on E + G = D u + y0), within [0, p_max]."""
        m = self.model
        q = m.constant_curvature(command)
        _, gravity = self._compiled.mass_and_bias(q, np.zeros(m.nq))  # C qd + G at rest: G
        statics = m.elastic_forces(q) + gravity
        return np.clip(self._hold @ (statics - self._y0), 0.0, self._p_max)

    def _outputs(self, x, command):
        """(C, y_ref): the weighted tracked outputs' rows on x (linearised at x) and their
        weighted references at the command, as W y = C x + (constant) -> W y_ref."""
        m = self.model
        if self.params.target == "section":
            return self._section_rows, self._section_sqrt_weights * np.asarray(command)
        q = x[: m.nq]
        J = tip_jacobian(m, q)
        w = np.sqrt(self.params.tip_weight)
        C = w * np.hstack([J, np.zeros_like(J)])
        # W y(x) ~ W (tip(q0) + J (q - q0)) = C x + W (tip(q0) - J q0)
        offset = w * (m.tip_position(q) - J @ q)
        target = w * m.tip_position(m.constant_curvature(command))
        return C, target - offset

    def plan(self, x: np.ndarray, u_prev: np.ndarray, command: np.ndarray):
        """Solve the QP at state x with applied pressures ``u_prev`` for ``command``: returns
        (the pressures over the horizon (horizon, 3N) [Pa] or None when the solve failed, the
        solve's wall time [s])."""
        p, H, nu = self.params, self.params.horizon, self._nu
        A, B, f = linearised_dynamics(self._compiled, self._D, self._y0, x, u_prev)
        Ad, Bd, cd = discretised(A, B * self._p_max, f, p.step)  # du in units of p_max
        C, target = self._outputs(x, command)
        nx = len(x)
        # Stacked predictions dx_k = Sx_k (free response) + Su_k dU, k = 1..H.
        G = np.zeros((H * C.shape[0], H * nu))
        e = np.zeros(H * C.shape[0])
        free = np.zeros(nx)
        blocks = []  # Ad^j Bd
        power = Bd
        for k in range(H):
            blocks.append(power)
            power = Ad @ power
        CB = [C @ block for block in blocks]  # the response of y_(k+1) to u_(k-i)
        ny = C.shape[0]
        for k in range(H):
            free = Ad @ free + cd
            w = np.sqrt(p.terminal_weight) if k == H - 1 else 1.0
            for j in range(k + 1):
                G[k * ny : (k + 1) * ny, j * nu : (j + 1) * nu] = CB[k - j]
            G[k * ny : (k + 1) * ny] *= w
            e[k * ny : (k + 1) * ny] = w * (C @ (x + free) - target)
        # The moves V (normalised), U = T V; cost |G (T V - u_prev) + e|^2 + eps |T V - u_ref|^2
        T = self._expand
        GT = G @ T
        u0 = np.tile(u_prev / self._p_max, H)
        ref = np.tile(self.holding_pressures(command) / self._p_max, H)
        eps = p.effort_weight
        Q = 2.0 * (GT.T @ GT + eps * (T.T @ T))
        b = 2.0 * (GT.T @ (e - G @ u0) - eps * (T.T @ ref))
        self._cost.evaluator().UpdateCoefficients(Q, b)
        start = np.zeros(T.shape[1])
        start[:nu] = u_prev / self._p_max
        self._rate_limit.evaluator().UpdateLowerBound(start - self._rate_bound)
        self._rate_limit.evaluator().UpdateUpperBound(start + self._rate_bound)
        began = time.perf_counter()
        result = self._solver.Solve(self._prog, None, self._options)
        elapsed = time.perf_counter() - began
        if not result.is_success():
            return None, elapsed
        U = self._expand @ result.GetSolution(self._U)
        if not np.all(np.isfinite(U)):
            return None, elapsed
        return U.reshape(H, nu) * self._p_max, elapsed

    def _update(self, context, discrete_state):
        x = self._state.Eval(context)
        command = self._command.Eval(context)
        fallback = self._fallback.Eval(context)
        for name, value in (("state", x), ("command", command), ("fallback_pressures", fallback)):
            if not np.all(np.isfinite(value)) or np.abs(value).max() > MAX_MAGNITUDE:
                raise system_error(
                    self,
                    f"input port '{name}' is not finite or beyond +-{MAX_MAGNITUDE:g}",
                    context,
                    str(value),
                )
        held = context.get_discrete_state(self.mpc_state).get_value()
        u_prev = held[: self._nu].copy()
        plan, elapsed = self.plan(np.array(x), u_prev, np.array(command))
        late = self.params.deadline is not None and elapsed > self.params.deadline
        used_fallback = plan is None or late
        target = np.asarray(fallback) if used_fallback else plan[0]
        step = self.params.max_pressure_rate / self.rate
        applied = np.clip(np.clip(target, u_prev - step, u_prev + step), 0.0, self._p_max)
        discrete_state.get_mutable_vector(self.mpc_state).SetFromVector(
            np.concatenate([applied, [elapsed], [1.0 if used_fallback else 0.0]])
        )


__all__ = [
    "LINEARISATION_STEP",
    "PredictiveController",
    "discretised",
    "linearised_dynamics",
    "move_lengths",
]
