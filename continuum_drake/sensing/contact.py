"""``MomentumObserver``: the external generalized force on a PCC robot (contact) from its state
and its actuators' force, without a force sensor (De Luca's generalized-momentum observer;
docs/estimation.md)."""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from continuum_drake.errors import system_error
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.multibody_chain import (
    DeclarePlantScratch,
    PlantScratch,
    internal_plant,
    multibody_projection,
    plant_scratch,
    projected_dynamics,
)
from continuum_drake.validation import require_fields, require_instance, require_rate


@dataclass
class ContactObserverConfig:
    """``gain`` K_O [1/s]: the observer's output follows the true external force as a
    first-order lag of time constant 1/K_O; ``rate`` [Hz] of its updates."""

    gain: float = 20.0
    rate: float = 250.0

    def __post_init__(self):
        require_fields(self)
        require_rate("gain", self.gain)
        require_rate("rate", self.rate)
        if not self.gain <= self.rate:
            raise ValueError(
                f"gain ({self.gain:g} /s) must be at most rate ({self.rate:g} Hz): the observer's "
                "discrete update is stable only for gain / rate < 2"
            )


class MomentumObserver(LeafSystem):
    """The external generalized force on ``model`` from its state and actuator force.

    .. pydrake_system::

        name: MomentumObserver
        input_ports:
        - state
        - tau
        output_ports:
        - external_force

    With p = M(q) qd and M qdd + C qd + G + K (q - q_rest) + D qd = tau + tau_ext, the
    residual r = K_O (p(t) - p(0) - int_0^t (tau + C^T qd - G - K (q - q_rest) - D qd + r) ds)
    obeys dr/dt = K_O (tau_ext - r): it follows tau_ext [N m, N] with time constant 1/K_O,
    whatever the motion, from ``state`` ([q; qd]: the estimator's, or the plant's when a
    configuration asks for ground truth) and ``tau`` (the actuators' generalized force) alone.
    C^T qd is M-dot qd - C qd, M-dot from a central difference of M along qd. Updated every
    1/``config.rate`` s (the integral by the rectangle rule); state [integral, r, p(0),
    started] in the Context.
    """

    def __init__(self, model: PccModel, config: ContactObserverConfig = ContactObserverConfig()):
        LeafSystem.__init__(self)
        require_instance("model", model, PccModel)
        require_instance("config", config, ContactObserverConfig)
        self.model, self.config = model, config
        nq = model.nq
        self.nq, self.h = nq, 1.0 / config.rate
        self.plant = internal_plant(model)
        self.P, self.p0 = multibody_projection(model)
        self._scratch = DeclarePlantScratch(self, self.plant)
        self._state = self.DeclareVectorInputPort("state", 2 * nq)
        self._tau = self.DeclareVectorInputPort("tau", nq)
        self.observer_state = self.DeclareDiscreteState(BasicVector(np.zeros(3 * nq + 1)))
        self.DeclarePeriodicDiscreteUpdateEvent(self.h, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "external_force",
            nq,
            lambda c, o: o.SetFromVector(
                c.get_discrete_state(self.observer_state).get_value()[nq : 2 * nq]
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _mass(self, scratch, q):
        self.plant.SetPositions(scratch.context, self.P @ q + self.p0)
        return self.P.T @ self.plant.CalcMassMatrix(scratch.context) @ self.P

    def momentum_terms(
        self, scratch: PlantScratch, q: np.ndarray, qd: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(p = M qd, tau + C^T qd - G - K (q - q_rest) - D qd minus tau) at (q, qd)."""
        model = self.model
        M, coriolis, gravity = projected_dynamics(  # C qd, and -G
            self.plant, scratch.context, self.P, self.p0, q, qd
        )
        step = 1e-6
        M_dot = (self._mass(scratch, q + step * qd) - self._mass(scratch, q - step * qd)) / (
            2 * step
        )
        drift = (
            M_dot @ qd
            - coriolis
            + gravity
            - model.stiffness * (q - model.rest_q)
            - model.damping * qd
        )
        return M @ qd, drift

    def _update(self, context, discrete_state):
        nq = self.nq
        s = context.get_discrete_state(self.observer_state).get_value()
        integral, r, p_start, started = s[:nq], s[nq : 2 * nq], s[2 * nq : 3 * nq], s[3 * nq]
        x = self._state.Eval(context)
        p, drift = self.momentum_terms(plant_scratch(self._scratch, context), x[:nq], x[nq:])
        if not started:
            p_start, integral, r = p, np.zeros(nq), np.zeros(nq)
        else:
            integral = integral + self.h * (self._tau.Eval(context) + drift + r)
            r = self.config.gain * (p - p_start - integral)
        if not np.all(np.isfinite(r)):
            raise system_error(self, "diverged", context)
        discrete_state.get_mutable_vector(self.observer_state).SetFromVector(
            np.concatenate([integral, r, p_start, [1.0]])
        )


__all__ = ["ContactObserverConfig", "MomentumObserver"]
