"""``PccPlant``: the PCC robot of ``continuum_drake.pcc.model`` as a scalar-templated Drake
system."""

import math
import sys
from collections.abc import Sequence
from typing import Optional, Union

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.framework import (
    BasicVector_,
    Context_,
    ContinuousState_,
    ContinuousStateIndex,
    LeafSystem_,
)
from pydrake.systems.scalar_conversion import TemplateSystem
from scipy.linalg.lapack import dposv as _dposv

from continuum_drake._scalar import ScalarVector, all_finite, values
from continuum_drake.errors import system_error
from continuum_drake.linalg import solve_spd
from continuum_drake.pcc.model import PccModel
from continuum_drake.pcc.multibody_chain import (
    DeclarePlantScratch,
    PlantScratch,
    internal_plant,
    multibody_projection,
    plant_scratch,
)
from continuum_drake.validation import require

DYNAMICS = ("compiled", "multibody", "newton_euler", "euler_lagrange")

MAX_STEP_ROTATION = 0.05
"""Largest joint rotation [rad] (or extension [m]) of one explicit-velocity step of the
discrete plant; faster motion is split into substeps."""

MAX_SUBSTEPS = 2000
"""Most substeps of one discrete update; needing more means the motion has diverged."""


@TemplateSystem.define("PccPlant_", scope=sys.modules[__name__])
def PccPlant_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The PCC robot as a continuous-time Drake system, state x = [q, qd].

        .. pydrake_system::

            name: PccPlant
            input_ports:
            - tau
            - external_forces
            output_ports:
            - state
            - q
            - section_bends
            - tendon_lengths
            - backbone_points
            - tip_position
            - generalized_acceleration

        Inputs: ``tau`` (nq) generalized forces, joint torques [N m] on u/v joints and axial
        forces [N] on arc-length coordinates; ``external_forces`` (nq, same units) for
        contact and disturbances, zero when unconnected. Outputs: ``state`` [q; qd];
        ``q``; ``section_bends`` (N x 2, or N x 3 with s, flattened) the summed (u, v) of each
        section's joints [rad] (and s [m]); ``tendon_lengths`` (3N) [m] by eq. 2.6-2.8;
        ``backbone_points`` ((S+1) x 3 flattened, base then segment tips) [m];
        ``tip_position`` (3) [m]; ``generalized_acceleration`` (nq) qdd of the continuous
        dynamics at the state and inputs [rad/s^2, m/s^2] (what IMUs feel: ``sensing.ImuArray``).
        Outputs but the last depend on the state only (no feedthrough).

        ``dynamics`` selects how M qdd = tau - C qd - G - E - R is evaluated:
        "compiled" (default, fastest): for float, ``pcc.compiled`` (the composite-rigid-body
        mass matrix and Algorithm 1's recursion compiled by numba), and for AutoDiffXd and
        Expression the "multibody" path; "multibody": M, C qd and G from Drake's
        MultibodyPlant algebra on an internal context of the same chain (``to_sdf``);
        "newton_euler": the dissertation's Algorithm 1 for the bias terms in Python;
        "euler_lagrange": eq. 3.26 with Christoffel symbols. All agree to rounding
        (tests/pcc/test_pcc.py, tests/pcc/test_compiled.py).

        ``time_step`` (default 0: continuous) > 0 makes the plant a discrete system, like
        MultibodyPlant's discrete mode, updated every time_step [s] by a semi-implicit Euler
        step with the linear springs and dampers implicit:
        (M + h D + h^2 K) qd+ = M qd + h (tau - C qd - G - K (q - q_rest)), q+ = q + h qd+.
        It is stable for the stiff damping of light segments at millisecond steps, its
        fixed points are exactly the static equilibria, and it lets a diagram with fast
        periodic events (the 2.5 kHz haptic loop) run without restarting an integrator at
        every event. The velocity terms C qd are explicit, which is stable while each step
        turns a joint by less than ``MAX_STEP_ROTATION``; faster motion (large inputs) is
        split into as many substeps as that needs (``MAX_SUBSTEPS`` at most).

        Failure behaviour: a non-finite input raises ``SimulationError`` (a ``ValueError``)
        naming the port and the time, a non-finite state names the state; a step that would
        need more than ``MAX_SUBSTEPS`` substeps raises ``SimulationError`` ("diverged"). No
        input reaches Drake's internal assertions (which would end the process).
        """

        def _construct(self, model, dynamics="compiled", time_step=0.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(model, PccModel):
                raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
            if dynamics not in DYNAMICS:
                raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
            # A real number (numpy scalars too), never a bool or a string.
            require(
                "time_step", time_step, lambda h: h >= 0, "a finite number >= 0 [s] (0: continuous)"
            )
            self.model = model
            self.dynamics = dynamics
            self._engine = dynamics if dynamics != "compiled" or T == float else "multibody"
            """The algorithm this scalar type runs ("compiled" falls back to "multibody")."""
            self._compiled = None
            if self._engine == "compiled":
                from continuum_drake.pcc.compiled import CompiledPccDynamics

                self._compiled = CompiledPccDynamics(model)
            self.time_step = float(time_step)
            nq = model.nq
            # The model vector sets the default state: straight, at rest length.
            x0 = np.concatenate([model.rest_q, np.zeros(nq)])
            self._tau_port = self.DeclareVectorInputPort("tau", nq)
            self._external_port = self.DeclareVectorInputPort("external_forces", nq)
            self.x_state = None
            """Discrete mode (time_step > 0): the discrete-state group of the state [q; qd]
            (2 nq); None in continuous mode (the state is then the continuous state)."""
            if self.time_step > 0:
                self.x_state = self.DeclareDiscreteState(BasicVector_[T](x0))
                self.DeclarePeriodicDiscreteUpdateEvent(self.time_step, 0.0, self._discrete_update)
                self.DeclareStateOutputPort("state", self.x_state)
                state_only = {self.xd_ticket()}
            else:
                self.DeclareContinuousState(BasicVector_[T](x0), nq, nq, 0)
                self.DeclareStateOutputPort("state", ContinuousStateIndex(0))
                state_only = {self.xc_ticket()}
            N = model.num_sections
            self.DeclareVectorOutputPort("q", nq, self._calc_q, prerequisites_of_calc=state_only)
            width = 3 if model.extensible else 2
            self.DeclareVectorOutputPort(
                "section_bends",
                N * width,
                lambda c, o: o.SetFromVector(model.section_bends(self._q(c)).reshape(-1)),
                prerequisites_of_calc=state_only,
            )
            self.DeclareVectorOutputPort(
                "tendon_lengths",
                3 * N,
                lambda c, o: o.SetFromVector(model.tendon_lengths(self._q(c))),
                prerequisites_of_calc=state_only,
            )
            self.DeclareVectorOutputPort(
                "backbone_points",
                3 * (model.num_segments + 1),
                lambda c, o: o.SetFromVector(model.backbone_points(self._q(c)).reshape(-1)),
                prerequisites_of_calc=state_only,
            )
            self.DeclareVectorOutputPort(
                "tip_position",
                3,
                lambda c, o: o.SetFromVector(model.tip_position(self._q(c))),
                prerequisites_of_calc=state_only,
            )
            self.DeclareVectorOutputPort(
                "generalized_acceleration",
                nq,
                self._calc_generalized_acceleration,
                prerequisites_of_calc=state_only
                | {
                    self.input_port_ticket(self._tau_port.get_index()),
                    self.input_port_ticket(self._external_port.get_index()),
                },
            )
            self._fast_derivatives = False
            if self._engine == "multibody":
                self._setup_multibody()

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, other.dynamics, other.time_step, converter=converter)

        def _setup_multibody(self):
            plant = internal_plant(self.model)
            if T == AutoDiffXd:
                plant = plant.ToAutoDiffXd()
            elif T == Expression:
                plant = plant.ToSymbolic()
            self._plant = plant
            P, p0 = multibody_projection(self.model)
            zeros = np.zeros_like(P)
            self._projection = (
                None
                if not self.model.extensible
                else (
                    P,
                    np.block([[P, zeros], [zeros, P]]),
                    np.concatenate([p0, np.zeros_like(p0)]),
                )
            )
            # Same coordinates: the plant's own forward dynamics (C++) does the solve, through
            # the scratch context's fixed applied force.
            self._scratch_entry = DeclarePlantScratch(
                self, plant, fix_applied=self._projection is None
            )
            self._stiffness = self.model.stiffness
            self._damping = self.model.damping
            self._rest = self.model.rest_q
            self._has_gravity = bool(np.any(self.model.gravity != 0))
            # The derivative's hot path (float, same coordinates): springs and dampers as one
            # product, -[K D] x + K q_rest; the plant's derivatives are already [qd, qdd].
            self._fast_derivatives = T == float and self._projection is None
            self._elastic = np.hstack([np.diag(self._stiffness), np.diag(self._damping)])
            self._spring_offset = self._stiffness * self._rest

        # ---------------------------------------------------------------- helpers
        def _scratch(self, context):
            """The internal plant's ``PlantScratch`` of ``context``, or a fresh one without a
            context."""
            if context is None:
                return PlantScratch(self._plant, self._projection is None)
            return plant_scratch(self._scratch_entry, context)

        def _x(self, context):
            if self.time_step > 0:
                return context.get_discrete_state(self.x_state).CopyToVector()
            return context.get_continuous_state_vector().CopyToVector()

        def _q(self, context):
            return self._x(context)[: self.model.nq]

        def _calc_q(self, context, output):
            output.SetFromVector(self._q(context))

        def _calc_generalized_acceleration(self, context, output):
            tau, x = self._inputs_and_state(context, self._x(context))
            nq = self.model.nq
            output.SetFromVector(self.accelerations(x[:nq], x[nq:], tau, context))

        def _summed_tau(self, context):
            """tau + external_forces (the latter zero when unconnected), unchecked."""
            tau = self._tau_port.Eval(context)
            if self._external_port.HasValue(context):
                tau = tau + self._external_port.Eval(context)
            return tau

        def _inputs_and_state(self, context, x):
            """(tau + external forces, x), checked: a non-finite entry raises ``SimulationError``
            naming the port or the state (for floats one reduction in the common case)."""
            tau = self._summed_tau(context)
            if T == float:
                if math.isfinite(tau.sum() + x.sum()):
                    return tau, x
            elif T == Expression or (all_finite(tau) and all_finite(x)):
                return tau, x
            if not all_finite(x):
                raise system_error(self, "state [q, qd] is not finite", context, str(values(x)))
            if not all_finite(tau):
                name = "tau" if not all_finite(self._tau_port.Eval(context)) else "external_forces"
                raise system_error(
                    self, f"input port '{name}' is not finite", context, str(values(tau))
                )
            return tau, x  # finite entries whose sum overflows

        def _multibody_accelerations(self, scratch, q, qd, tau, x=None):
            plant, ctx = self._plant, scratch.context
            net = tau - self._stiffness * (q - self._rest) - self._damping * qd
            if self._projection is None:
                plant.SetPositionsAndVelocities(ctx, np.concatenate([q, qd]) if x is None else x)
                scratch.applied.GetMutableData().get_mutable_value().SetFromVector(net)
                return plant.EvalTimeDerivatives(ctx).CopyToVector()[self.model.nq :]
            # Shared arc lengths: the full chain's M and bias projected onto q (q_full = P q + p0).
            M, bias = self._mass_and_bias(
                scratch, q, qd, np.concatenate([q, qd]) if x is None else x
            )
            rhs = net - bias
            if T == float:
                _, qdd, info = _dposv(M, rhs)
                if info == 0:
                    return qdd
            return solve_spd(M, rhs)

        def _mass_and_bias(self, scratch, q, qd, x):
            """M(q) and C(q, qd) qd + G(q) (springs and dampers excluded)."""
            if self._engine != "multibody":
                M = self.model.mass_matrix(q)
                if self.dynamics == "newton_euler":
                    bias = (
                        self.model.inverse_dynamics(q, qd, 0.0 * qd)
                        - self.model.elastic_forces(q)
                        - self.model.damping_forces(qd)
                    )
                else:
                    bias = self.model.coriolis_matrix(q, qd) @ qd + self.model.gravity_forces(q)
                return M, bias
            plant, ctx = self._plant, scratch.context
            if self._projection is None:
                plant.SetPositionsAndVelocities(ctx, x)
                M = plant.CalcMassMatrix(ctx)
                bias = plant.CalcBiasTerm(ctx)
                if self._has_gravity:
                    bias = bias - plant.CalcGravityGeneralizedForces(ctx)
                return M, bias
            P, P2, p02 = self._projection
            plant.SetPositionsAndVelocities(ctx, P2 @ x + p02)
            bias = plant.CalcBiasTerm(ctx)
            if self._has_gravity:
                bias = bias - plant.CalcGravityGeneralizedForces(ctx)
            return P.T @ plant.CalcMassMatrix(ctx) @ P, P.T @ bias

        def _discrete_update(self, context, discrete_state):
            tau, x = self._inputs_and_state(
                context, context.get_discrete_state(self.x_state).CopyToVector()
            )
            nq, h, done, substeps = self.model.nq, self.time_step, 0.0, 0
            if self._compiled is not None:
                x_new, substeps = self._compiled.implicit_steps(
                    x, tau, h, MAX_STEP_ROTATION, MAX_SUBSTEPS
                )
                if substeps < 0:
                    speed = float(np.abs(x_new[nq:]).max())
                    problem = (
                        f"diverged (more than {MAX_SUBSTEPS} substeps of its {h:g} s step; "
                        f"joint speed {speed:.3g})"
                        if substeps == -1
                        else "diverged (its step's matrix is not positive definite)"
                    )
                    raise system_error(self, problem, context)
                discrete_state.get_mutable_vector(self.x_state).SetFromVector(x_new)
                return
            scratch = self._scratch(context) if self._engine == "multibody" else None
            if T == Expression:  # symbolic: one step (no speed to choose substeps from)
                discrete_state.get_mutable_vector(self.x_state).SetFromVector(
                    self._implicit_step(scratch, x, tau, h)
                )
                return
            while h - done > 1e-12 * h:
                speed = float(np.abs(x[nq:] if T == float else values(x[nq:])).max())
                dt = min(h - done, MAX_STEP_ROTATION / speed) if speed > 0 else h - done
                substeps += 1
                if substeps > MAX_SUBSTEPS or not math.isfinite(speed):
                    raise system_error(
                        self,
                        f"diverged (more than {MAX_SUBSTEPS} substeps of its "
                        f"{h:g} s step; joint speed {speed:.3g})",
                        context,
                    )
                x = self._implicit_step(scratch, x, tau, dt)
                done += dt
            discrete_state.get_mutable_vector(self.x_state).SetFromVector(x)

        def _implicit_step(self, scratch, x, tau, h):
            """One step of length h: (M + h D + h^2 K) qd+ = M qd + h (tau - C qd - G
            - K (q - q_rest))."""
            nq = self.model.nq
            q, qd = x[:nq], x[nq:]
            M, bias = self._mass_and_bias(scratch, q, qd, x)
            k, b = self.model.stiffness, self.model.damping
            A = M + np.diag(h * b + h * h * k)
            rhs = M @ qd + h * (tau - bias - k * (q - self.model.rest_q))
            qd_new = None
            if T == float:
                _, qd_new, info = _dposv(A, rhs)
                if info != 0:
                    qd_new = None
            if qd_new is None:
                qd_new = solve_spd(A, rhs)
            return np.concatenate([q + h * qd_new, qd_new])

        def accelerations(
            self,
            q: ScalarVector,
            qd: ScalarVector,
            tau: ScalarVector,
            context: Optional[Context_[T]] = None,
        ) -> np.ndarray:
            """qdd [rad/s^2, m/s^2] for state (q, qd) under generalized force tau (``context``, a
            context of this plant, lends its scratch; without it a fresh one is made)."""
            if self._engine == "compiled":
                check = self.model.check_coordinates
                q, qd, tau = check("q", q), check("qd", qd), check("tau", tau)
                x = np.concatenate([q, qd]).astype(float)
                qdd = self._compiled.derivatives(x, np.asarray(tau, dtype=float))[self.model.nq :]
                if not math.isfinite(qdd.sum()):
                    raise ValueError(
                        f"qdd is not finite at q = {q} (the mass matrix is not positive definite)"
                    )
                return qdd
            if self._engine == "multibody":
                return self._multibody_accelerations(self._scratch(context), q, qd, tau)
            return self.model.forward_dynamics(q, qd, tau, method=self.dynamics)

        def DoCalcTimeDerivatives(
            self, context: Context_[T], derivatives: ContinuousState_[T]
        ) -> None:
            """[qd; qdd] of the continuous mode (nothing in discrete mode)."""
            if self.time_step > 0:
                # Discrete mode: no continuous state (other systems in a diagram may have some).
                return
            if self._compiled is not None:
                x = context.get_continuous_state_vector().CopyToVector()
                tau = self._summed_tau(context)
                derivative = self._compiled.derivatives(x, tau)
                if math.isfinite(derivative.sum()):
                    derivatives.SetFromVector(derivative)
                    return
                self._inputs_and_state(context, x)  # names a non-finite input or state
                raise system_error(
                    self,
                    "derivative is not finite (the mass matrix is not positive definite, or the "
                    "state or the inputs overflow)",
                    context,
                    str(x[: self.model.nq]),
                )
            if self._fast_derivatives:
                x = context.get_continuous_state_vector().CopyToVector()
                tau = self._summed_tau(context)
                if math.isfinite(tau.sum() + x.sum()):
                    scratch = plant_scratch(self._scratch_entry, context)
                    plant, ctx = self._plant, scratch.context
                    plant.SetPositionsAndVelocities(ctx, x)
                    scratch.applied.GetMutableData().get_mutable_value().SetFromVector(
                        tau + self._spring_offset - self._elastic @ x
                    )
                    derivatives.SetFromVector(plant.EvalTimeDerivatives(ctx).CopyToVector())
                    return
            tau, x = self._inputs_and_state(
                context, context.get_continuous_state_vector().CopyToVector()
            )
            nq = self.model.nq
            q, qd = x[:nq], x[nq:]
            if self._engine == "multibody":
                qdd = self._multibody_accelerations(self._scratch(context), q, qd, tau, x)
            else:
                qdd = self.accelerations(q, qd, tau)
            derivatives.get_mutable_vector().SetFromVector(np.concatenate([qd, qdd]))

        def set_configuration(
            self,
            context: Context_[T],
            q: Union[np.ndarray, Sequence[float]],
            qd: Optional[Union[np.ndarray, Sequence[float]]] = None,
        ) -> None:
            """Write q (and qd, default zero) into a context of this plant."""
            q = self.model.check_coordinates("q", np.asarray(q, dtype=float))
            qd = (
                np.zeros_like(q)
                if qd is None
                else self.model.check_coordinates("qd", np.asarray(qd, dtype=float))
            )
            if self.time_step > 0:
                context.SetDiscreteState(self.x_state, np.concatenate([q, qd]))
            else:
                context.SetContinuousState(np.concatenate([q, qd]))

    return Impl


PccPlant = PccPlant_[None]
"""PccPlant(model, dynamics="compiled", time_step=0.0): see ``PccPlant_``."""
