"""``ReactionCancelling``: feed-forward of the distal sections' dynamic coupling onto the proximal
section's actuators (3.5: the OctArm's muscle pressures, a Tendril's tendon tensions), through the
PCC model's mass matrix and bias terms (docs/control.md)."""

import sys
from typing import Optional, Union

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS
from continuum_drake.control.actuator_inputs import (
    ActuatorInputs,
    actuator_inputs,
    require_scalar_support,
)
from continuum_drake.errors import require_bounded_inputs
from continuum_drake.linalg import solve_spd
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.model import MAX_MAGNITUDE
from continuum_drake.slave import MuscleParams, section_force_map
from continuum_drake.validation import require_int, require_positive

MAX_CORRECTION_FRACTION = 0.5
"""The largest correction, as a fraction of the actuators' range (p_max for a muscle); beyond
it the correction is held at the bound (the feed-forward never drives an actuator alone)."""


@TemplateSystem.define("ReactionCancelling_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def ReactionCancelling_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The proximal section's reaction to the motion of the sections beyond it, cancelled
        by feed-forward on its actuators.

        .. pydrake_system::

            name: ReactionCancelling
            input_ports:
            - state
            - pressures (or tensions)
            output_ports:
            - pressure_correction (or tension_correction)

        ``actuators`` (``ActuatorInputs``; ``MuscleParams`` for the OctArm's ``MuscleInputs``)
        names the ports. Every 1/rate s, from the state [q; qd] (2 nq) and the controller's
        inputs u (pressures [Pa] or tensions [N]): the other sections' accelerations with the
        held section still, qdd_d = M_dd^-1 [tau(u) - K (q - q_rest) - D qd - C qd - G]_d
        (eq. 3.32's rows); the generalized force the held section's joints need to stay still
        under them, tau_p = M_pd qdd_d + [C qd + G]_p (the coupling and the bias); and the
        change of the held section's own inputs whose force gives it in the least-squares
        sense over the section's joints (``ActuatorInputs.correction``: J^-T tau / c_p for the
        muscles; for tendons, >= 0 by non-negative least squares), the other inputs' entries
        zero, limited to +-``MAX_CORRECTION_FRACTION`` of the inputs' range and to ``max_step``
        of change per update (default a tenth of the range). The output is held between
        updates (no feedthrough: the inputs may be the saturated sum it is added to).
        ``section`` picks the section held (0: the proximal). A non-finite input raises
        ``SimulationError`` naming the port."""

        def _construct(
            self,
            model: PccModel,
            actuators: Union[ActuatorInputs, MuscleParams, None] = None,
            rate: float = 250.0,
            section: int = 0,
            max_step: Optional[float] = None,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(model, PccModel):
                raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
            actuators = actuator_inputs(model, actuators)
            require_scalar_support("ReactionCancelling", actuators, T)
            require_positive("rate", rate)
            require_int("section", section, 0, model.num_sections - 2)
            self.model, self.actuators, self.rate, self.section = model, actuators, rate, section
            nq = model.nq
            span = actuators.upper - actuators.lower
            self.max_step = span / 10 if max_step is None else float(max_step)
            require_positive("max_step", self.max_step)
            S = section_force_map(model)
            rows = slice(3 * section, 3 * section + 3)
            self._joints = np.flatnonzero(np.any(S[:, rows] != 0, axis=1))
            """The joints of the held section (q indices)."""
            self._others = np.setdiff1d(np.arange(nq), self._joints)
            self._bound = MAX_CORRECTION_FRACTION * span
            self._compiled = None
            if T == float:
                from continuum_drake.pcc.compiled import CompiledPccDynamics

                self._compiled = CompiledPccDynamics(model)
            self._state = self.DeclareVectorInputPort("state", 2 * nq)
            self._inputs = self.DeclareVectorInputPort(actuators.port, actuators.size)
            self.correction_state = self.DeclareDiscreteState(
                BasicVector_[T](np.zeros(actuators.size))
            )
            """The held correction of the inputs (pressures [Pa] or tensions [N])."""
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
            self.DeclareStateOutputPort(actuators.correction_port, self.correction_state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.model,
                other.actuators,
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

        def feedforward(self, x: np.ndarray, inputs: np.ndarray) -> np.ndarray:
            """The correction of the inputs for state x and applied ``inputs``, before the
            bound and the rate limit."""
            m = self.model
            q, qd = x[: m.nq], x[m.nq :]
            M, bias = self._mass_and_bias(q, qd)
            tau = self.actuators.force(x, inputs) - m.stiffness * (q - m.rest_q) - m.damping * qd
            p, d = self._joints, self._others
            # The other sections' accelerations with the held section still (its rows of M
            # would otherwise feed its own controller's torque back into the correction).
            Mdd, rhs = M[np.ix_(d, d)], (tau - bias)[d]
            qdd_d = np.linalg.solve(Mdd, rhs) if T == float else solve_spd(Mdd, rhs)
            needed = 0.0 * np.asarray(qd)
            needed[p] = M[np.ix_(p, d)] @ qdd_d + bias[p]
            own = self.actuators.section_inputs[self.section]
            return self.actuators.correction(x, inputs, needed, p, own)

        def _update(self, context, discrete_state):
            x = self._state.Eval(context)
            inputs = self._inputs.Eval(context)
            require_bounded_inputs(
                self, context, {"state": x, self.actuators.port: inputs}, MAX_MAGNITUDE
            )
            held = context.get_discrete_state(self.correction_state).CopyToVector()
            target = np.clip(self.feedforward(x, inputs), -self._bound, self._bound)
            step = np.clip(target - held, -self.max_step, self.max_step)
            discrete_state.get_mutable_vector(self.correction_state).SetFromVector(held + step)

    return Impl


ReactionCancelling = ReactionCancelling_[None]
"""ReactionCancelling(model, actuators=MuscleParams(), rate=250, section=0, max_step=range/10):
see ``ReactionCancelling_``."""

__all__ = [
    "MAX_CORRECTION_FRACTION",
    "ReactionCancelling",
    "ReactionCancelling_",
]
