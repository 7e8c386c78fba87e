"""``PredictiveController``: model predictive control (5.2) of the OctArm's muscle pressures
(``MuscleInputs``) or a Tendril's tendon tensions (``tendons.TensionInputs``) on the PCC dynamics
linearised at every update, a convex QP solved by OSQP or Clarabel through Drake's
``MathematicalProgram``, with today's controller's inputs as the fallback (docs/control.md)."""

import time
from typing import Optional

import numpy as np
import scipy.linalg
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    OsqpSolver,
    SolverOptions,
)
from pydrake.systems.framework import BasicVector, LeafSystem

from continuum_drake.control.actuator_inputs import (
    ActuatorInputs,
    MuscleInputs,
    require_actuator_inputs,
)
from continuum_drake.control_settings import MpcParams
from continuum_drake.errors import require_bounded_inputs
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.compiled import CompiledPccDynamics
from continuum_drake.pcc.loads import tip_jacobian
from continuum_drake.pcc.model import MAX_MAGNITUDE
from continuum_drake.validation import require_int

LINEARISATION_STEP = 1e-6
"""Forward-difference step of the state Jacobian [rad, m, rad/s, m/s]."""


def linearised_dynamics(
    compiled: CompiledPccDynamics,
    actuators: ActuatorInputs,
    x: np.ndarray,
    u: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, f) of x' = f(x, u) at (x, u) for the inputs u of ``actuators``
    (``ActuatorInputs``): A = df/dx (2nq, 2nq) by forward differences of the compiled dynamics
    under the actuators' force at each x, B = df/du = [0; M^-1 dtau/du], f = f(x, u) (eq.
    3.32)."""
    n = compiled.model.nq
    tau = actuators.force(x, u)
    f = compiled.derivatives(x, tau)
    A = np.empty((2 * n, 2 * n))
    for j in range(2 * n):
        shifted = x.copy()
        shifted[j] += LINEARISATION_STEP
        force = actuators.force(shifted, u) if actuators.depends_on_state else tau
        A[:, j] = (compiled.derivatives(shifted, force) - f) / LINEARISATION_STEP
    M, _ = compiled.mass_and_bias(x[:n], x[n:])
    F = actuators.force_map(x, u)
    B = np.vstack([np.zeros((n, F.shape[1])), np.linalg.solve(M, F)])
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
    require_int("horizon", horizon, 1)
    require_int("moves", moves, 1, horizon)
    lengths, used = [], 0
    for k in range(moves - 1):
        n = min(2**k, horizon - used - (moves - 1 - k))
        lengths.append(n)
        used += n
    lengths.append(horizon - used)
    return lengths


class PredictiveController(LeafSystem):
    """Model predictive control of a robot's actuators to the held command.

    .. pydrake_system::

        name: PredictiveController
        input_ports:
        - state
        - command
        - fallback_pressures (or fallback_tensions)
        output_ports:
        - pressures (or tensions)
        - solve_time
        - fallback

    ``actuators`` says what the robot takes (``ActuatorInputs``): ``MuscleInputs`` (the
    OctArm's pressures [Pa]) or ``tendons.TensionInputs`` (a Tendril's tendon tensions [N]);
    ports are named after them. Every 1/rate s, from ``state`` [q; qd] (2 nq; the loop's
    sensing), the applied inputs u_prev and the ``command`` (per section U, V [rad] and,
    extensible, s [m]; the slave's held command):
    the model's dynamics linearised at (x, u_prev) and held over ``step`` [s] (the matrix
    exponential), a horizon of ``horizon`` input vectors in ``moves`` blocks, and the QP
    min sum_k w_k |W (y_k - r)|^2 + e sum_k |(u_k - u_ref) / u_max|^2 subject to the
    actuators' box and |u_k - u_(k-1)| <= their rate (max_pressure_rate or max_tension_rate)
    x (1/rate for the first move, step after); y the section bends (target "section", W^2:
    bend_weight, axial_weight / L^2) or the tip position (target "tip", linearised; W^2:
    tip_weight), r the command's, w_k 1 and terminal_weight at the last step, u_ref the inputs
    that hold the command statically. The QP is solved by OSQP or Clarabel
    (``MathematicalProgram``, built once, its coefficients updated). Its first move is applied.
    When the solve fails (refused, not optimal, the iteration limit) or the update exceeds
    ``deadline``, the ``fallback_*`` inputs (today's controller's) are applied instead, within
    the same box and rate limit. Outputs (held between updates): the inputs; ``solve_time`` (1)
    [s] of the last QP solve (wall clock: the one output that depends on the machine);
    ``fallback`` (1): 1.0 when the last update used the fallback. The inputs it reads are the
    other systems' held outputs of the previous update (they update at the same instants): it
    lags the command and the fallback by one period. float only (an optimiser is not
    differentiated); its QP is one per system, so one system serves one simulation at a
    time. A non-finite or huge input raises
    ``SimulationError`` naming the port."""

    def __init__(
        self,
        model: PccModel,
        actuators: ActuatorInputs,
        rate: float = 250.0,
        params: MpcParams = MpcParams(),
    ) -> None:
        LeafSystem.__init__(self)
        if not isinstance(model, PccModel):
            raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
        require_actuator_inputs(model, actuators)
        if not isinstance(params, MpcParams):
            raise ValueError(f"params must be MpcParams, got {type(params).__name__}")
        if not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"rate must be a positive number [Hz], got {rate!r}")
        self.model, self.actuators, self.rate, self.params = model, actuators, float(rate), params
        N, nq = model.num_sections, model.nq
        self._compiled = CompiledPccDynamics(model)
        H, nu, scale = params.horizon, actuators.size, actuators.upper
        self._nu, self._scale = nu, scale
        lengths = move_lengths(H, params.moves)
        self._expand = np.kron(
            np.repeat(np.eye(len(lengths)), lengths, axis=0), np.eye(nu)
        )  # (H nu, moves nu): the inputs of every step from the moves'
        nm = len(lengths) * nu
        # The tracked outputs: section bends (2N or 3N rows of q) weighted by W.
        bend_map = model.bend_map
        width = bend_map.shape[0] // N
        weights = np.tile([params.bend_weight] * 2 + [0.0] * (width - 2), N)
        if width == 3:
            for i, sec in enumerate(model.sections):
                weights[3 * i + 2] = params.axial_weight / sec.length**2
        self._command_size = bend_map.shape[0]
        self._section_rows = np.sqrt(weights)[:, None] * np.hstack(
            [bend_map, np.zeros_like(bend_map)]
        )
        self._section_sqrt_weights = np.sqrt(weights)
        # The QP in normalised inputs (u / u_max): built once, coefficients updated.
        prog = MathematicalProgram()
        U = prog.NewContinuousVariables(nm, "u")
        self._cost = prog.AddQuadraticCost(np.eye(nm), np.zeros(nm), U, is_convex=True)
        prog.AddBoundingBoxConstraint(actuators.lower / scale, 1.0, U)
        difference = np.eye(nm) - np.eye(nm, k=-nu)
        self._rate_limit = prog.AddLinearConstraint(difference, -np.ones(nm), np.ones(nm), U)
        self._prog, self._U = prog, U
        self._max_step = actuators.max_rate(params) / self.rate
        first = self._max_step / scale
        later = actuators.max_rate(params) * params.step / scale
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
        self._command = self.DeclareVectorInputPort("command", self._command_size)
        self._fallback = self.DeclareVectorInputPort(f"fallback_{actuators.port}", nu)
        initial = np.concatenate([actuators.rest, [0.0, 0.0]])
        self.mpc_state = self.DeclareDiscreteState(BasicVector(initial))
        """Discrete state: [inputs (pressures [Pa] or tensions [N]), last solve time [s],
        fallback flag]."""
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.rate, 0.0, self._update)
        for name, rows in (
            (actuators.port, slice(0, nu)),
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

    def holding_inputs(self, command: np.ndarray) -> np.ndarray:
        """The inputs whose forces best hold the command's constant-curvature shape at rest
        (against E + G), within the actuators' box."""
        m = self.model
        q = m.constant_curvature(command)
        _, gravity = self._compiled.mass_and_bias(q, np.zeros(m.nq))  # C qd + G at rest: G
        return self.actuators.holding(q, m.elastic_forces(q) + gravity)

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

    def plan(
        self, x: np.ndarray, u_prev: np.ndarray, command: np.ndarray
    ) -> tuple[Optional[np.ndarray], float]:
        """Solve the QP at state x with applied inputs ``u_prev`` for ``command``: returns (the
        inputs over the horizon (horizon, size), or None when the solve failed or the model's
        linearisation there is not finite, and the solve's wall time [s])."""
        p, H, nu, scale = self.params, self.params.horizon, self._nu, self._scale
        with np.errstate(all="ignore"):  # a state far outside the model's range overflows
            A, B, f = linearised_dynamics(self._compiled, self.actuators, x, u_prev)
            finite = all(np.all(np.isfinite(m)) for m in (A, B, f))
            Ad, Bd, cd = discretised(A, B * scale, f, p.step) if finite else (A, B, f)
        if not (finite and all(np.all(np.isfinite(m)) for m in (Ad, Bd, cd))):
            return None, 0.0  # no model to predict with: the fallback
        C, target = self._outputs(x, command)
        nx, ny = len(x), C.shape[0]
        # Stacked predictions dx_k = (free response) + Su_k dU, k = 1..H.
        G = np.zeros((H * ny, H * nu))
        e = np.zeros(H * ny)
        blocks, power = [], Bd  # Ad^j Bd
        for _ in range(H):
            blocks.append(power)
            power = Ad @ power
        CB = [C @ block for block in blocks]  # the response of y_(k+1) to u_(k-i)
        free = np.zeros(nx)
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
        u0 = np.tile(u_prev / scale, H)
        ref = np.tile(self.holding_inputs(command) / scale, H)
        eps = p.effort_weight
        Q = 2.0 * (GT.T @ GT + eps * (T.T @ T))
        b = 2.0 * (GT.T @ (e - G @ u0) - eps * (T.T @ ref))
        self._cost.evaluator().UpdateCoefficients(Q, b, 0.0, is_convex=True)  # G^T G + e I
        start = np.zeros(T.shape[1])
        start[:nu] = u_prev / scale
        self._rate_limit.evaluator().UpdateLowerBound(start - self._rate_bound)
        self._rate_limit.evaluator().UpdateUpperBound(start + self._rate_bound)
        began = time.perf_counter()
        try:
            result = self._solver.Solve(self._prog, None, self._options)
        except (RuntimeError, ValueError):  # the solver refused the problem: the fallback
            return None, time.perf_counter() - began
        elapsed = time.perf_counter() - began
        if not result.is_success():
            return None, elapsed
        U = self._expand @ result.GetSolution(self._U)
        if not np.all(np.isfinite(U)):
            return None, elapsed
        return U.reshape(H, nu) * scale, elapsed

    def _update(self, context, discrete_state):
        inputs = {
            port.get_name(): np.array(port.Eval(context))
            for port in (self._state, self._command, self._fallback)
        }
        require_bounded_inputs(self, context, inputs, MAX_MAGNITUDE)
        x, command, fallback = inputs.values()
        held = context.get_discrete_state(self.mpc_state).get_value()
        u_prev = held[: self._nu].copy()
        began = time.perf_counter()
        plan, elapsed = self.plan(x, u_prev, command)
        # The deadline bounds the whole update (linearisation, condensing and the solve).
        late = (
            self.params.deadline is not None and time.perf_counter() - began > self.params.deadline
        )
        used_fallback = plan is None or late
        target = np.asarray(fallback) if used_fallback else plan[0]
        step = self._max_step
        applied = np.clip(
            np.clip(target, u_prev - step, u_prev + step),
            self.actuators.lower,
            self.actuators.upper,
        )
        discrete_state.get_mutable_vector(self.mpc_state).SetFromVector(
            np.concatenate([applied, [elapsed], [1.0 if used_fallback else 0.0]])
        )


__all__ = [
    "LINEARISATION_STEP",
    "ActuatorInputs",
    "MuscleInputs",
    "PredictiveController",
    "discretised",
    "linearised_dynamics",
    "move_lengths",
]
