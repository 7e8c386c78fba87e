"""``ReactionCancelling``: feed-forward of the distal sections' dynamic coupling onto the proximal
section's muscle pressures (3.5), through the PCC model's mass matrix and bias terms
(docs/control.md)."""

import sys
from typing import Optional

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS
from continuum_drake.errors import require_bounded_inputs
from continuum_drake.kinematics import block_tendon_jacobian
from continuum_drake.linalg import solve_spd
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.model import MAX_MAGNITUDE
from continuum_drake.slave import MuscleParams, muscle_actuation_map, section_force_map
from continuum_drake.validation import require_int, require_positive

MAX_CORRECTION_FRACTION = 0.5
"""The largest pressure correction, as a fraction of p_max; beyond it the correction is held
at the bound (the feed-forward never drives a muscle alone)."""


@TemplateSystem.define("ReactionCancelling_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def ReactionCancelling_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The proximal section's reaction to the motion of the sections beyond it, cancelled
        by feed-forward on its muscles.

        .. pydrake_system::

            name: ReactionCancelling
            input_ports:
            - state
            - pressures
            output_ports:
            - pressure_correction

        Every 1/rate s, from the state [q; qd] (2 nq) and the controller's pressures p (3N)
        [Pa]: the other sections' accelerations with the held section still,
        qdd_d = M_dd^-1 [tau(p) - K (q - q_rest) - D qd - C qd - G]_d (eq. 3.32's rows); the
        generalized force the held section's joints need to stay still under them,
        tau_p = M_pd qdd_d + [C qd + G]_p (the coupling and the bias); the section torque
        (U, V, s) that gives it
        in the least-squares sense over the section's joints; and the pressure correction
        J^-T tau / c_p of that section's muscles (the other sections' entries zero), limited
        to +-``MAX_CORRECTION_FRACTION`` p_max and to ``max_step`` [Pa] of change per update.
        The output is held between updates (no feedthrough: ``pressures`` may be the
        saturated sum it is added to). ``section`` picks the section held (0: the proximal).
        A non-finite input raises ``SimulationError`` naming the port."""

        def _construct(
            self,
            model: PccModel,
            muscles: MuscleParams = MuscleParams(),
            rate: float = 250.0,
            section: int = 0,
            max_step: Optional[float] = None,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(model, PccModel):
                raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
            require_positive("rate", rate)
            require_int("section", section, 0, model.num_sections - 2)
            self.model, self.muscles, self.rate, self.section = model, muscles, rate, section
            N, nq = model.num_sections, model.nq
            self.max_step = muscles.p_max / 10 if max_step is None else float(max_step)
            require_positive("max_step", self.max_step)
            self._tau_of_pressure = muscle_actuation_map(model, muscles)  # (D, y0)
            S = section_force_map(model)
            rows = slice(3 * section, 3 * section + 3)
            self._joints = np.flatnonzero(np.any(S[:, rows] != 0, axis=1))
            """The joints of the held section (q indices)."""
            self._others = np.setdiff1d(np.arange(nq), self._joints)
            # Least squares over the section's joints: tau_section = pinv(S_p) tau_p.
            self._section_of_joints = np.linalg.pinv(S[self._joints][:, rows])
            J = block_tendon_jacobian([s.d for s in model.sections])[rows, rows]
            self._pressure_of_torque = np.linalg.inv(J.T) / muscles.force_per_pressure(section)
            self._bound = MAX_CORRECTION_FRACTION * muscles.p_max
            self._compiled = None
            if T == float:
                from continuum_drake.pcc.compiled import CompiledPccDynamics

                self._compiled = CompiledPccDynamics(model)
            self._state = self.DeclareVectorInputPort("state", 2 * nq)
            self._pressures = self.DeclareVectorInputPort("pressures", 3 * N)
            self.correction_state = self.DeclareDiscreteState(BasicVector_[T](np.zeros(3 * N)))
            """The held pressure correction (3N) [Pa]."""
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
            self.DeclareStateOutputPort("pressure_correction", self.correction_state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.model,
                other.muscles,
                other.rate,
                other.section,
                other.max_step,
                converter=converter,
            )

        def _mass_and_bias(self, q, qd):
            if self._compiled is not None:
                return self._compiled.mass_and_bias(np.asarray(q, float), np.asarray(qd, float))
            m = self.model
            bias = m.inverse_dynamics(q, qd, 0 * qd) - m.elastic_forces(q) - m.damping_forces(qd)
            return m.mass_matrix(q), bias

        def feedforward(self, x: np.ndarray, pressures: np.ndarray) -> np.ndarray:
            """The pressure correction (3N) [Pa] for state x and applied ``pressures``, before
            the bound and the rate limit."""
            m = self.model
            q, qd = x[: m.nq], x[m.nq :]
            M, bias = self._mass_and_bias(q, qd)
            D, y0 = self._tau_of_pressure
            tau = D @ pressures + y0 - m.stiffness * (q - m.rest_q) - m.damping * qd
            p, d = self._joints, self._others
            # The other sections' accelerations with the held section still (its rows of M
            # would otherwise feed its own controller's torque back into the correction).
            Mdd, rhs = M[np.ix_(d, d)], (tau - bias)[d]
            qdd_d = np.linalg.solve(Mdd, rhs) if T == float else solve_spd(Mdd, rhs)
            needed = M[np.ix_(p, d)] @ qdd_d + bias[p]
            correction = 0.0 * np.asarray(pressures)
            rows = slice(3 * self.section, 3 * self.section + 3)
            correction[rows] = self._pressure_of_torque @ (self._section_of_joints @ needed)
            return correction

        def _update(self, context, discrete_state):
            x = self._state.Eval(context)
            pressures = self._pressures.Eval(context)
            require_bounded_inputs(
                self, context, {"state": x, "pressures": pressures}, MAX_MAGNITUDE
            )
            held = context.get_discrete_state(self.correction_state).CopyToVector()
            target = np.clip(self.feedforward(x, pressures), -self._bound, self._bound)
            step = np.clip(target - held, -self.max_step, self.max_step)
            discrete_state.get_mutable_vector(self.correction_state).SetFromVector(held + step)

    return Impl


ReactionCancelling = ReactionCancelling_[None]
"""ReactionCancelling(model, muscles, rate=250, section=0, max_step=p_max/10): see
``ReactionCancelling_``."""

__all__ = ["MAX_CORRECTION_FRACTION", "ReactionCancelling", "ReactionCancelling_"]
