"""``TendonStateEstimator``: a tendon-driven robot's state [q; qd] from its tendons' own sensors
(the load cells and motor encoders), for the model-based controllers (docs/tendons.md)."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from continuum_drake.errors import system_error
from continuum_drake.kinematics import MAX_BEND
from continuum_drake.pcc.model import PccModel
from continuum_drake.tendons.controller import sensed_path_lengths
from continuum_drake.tendons.routing import TendonGeometry, TendonRouting
from continuum_drake.validation import require_instance, require_int, require_positive

GAUSS_NEWTON_STEPS = 3
"""Gauss-Newton steps per update, each from the last (the bends move little in 1/rate s)."""


class TendonStateEstimator(LeafSystem):
    """The constant-curvature state of a tendon-driven robot from its tendons' sensors.

    .. pydrake_system::

        name: TendonStateEstimator
        input_ports:
        - tensions
        - motor_positions
        output_ports:
        - state
        - bends

    Every 1/rate s, from the motor-side ``tensions`` t [N] (load cells) and ``motor_positions``
    x [m] (encoders): each tendon's path length L = L_rest - x + t / k (``routing.stiffness``),
    as ``TendonController`` reads them; the section bends b (2N: U, V [rad]) whose
    constant-curvature configuration q(b) (``PccModel.constant_curvature``) has those path
    lengths, by ``GAUSS_NEWTON_STEPS`` Gauss-Newton steps of least squares
    b += pinv(J(q) S^+) (L - L(q(b))) from the last estimate (J the routing Jacobian, S^+ the
    even spread), each bend within ``kinematics.MAX_BEND``; the bend rate, a sampled difference
    low-passed with time constant ``rate_filter`` [s]. Outputs (held between updates):
    ``state`` [q(b); S^+ db/dt] (2 nq) and ``bends`` (2N) [rad]. It sees each section's mean
    bend only (2 numbers per section from its tendons): the joints of a section bent unevenly
    read as their mean. float only. Needs an inextensible model and at least 3 tendons per
    section (``ValueError`` otherwise); a non-finite input raises ``SimulationError`` naming the
    port."""

    def __init__(
        self,
        model: PccModel,
        routing: TendonRouting = TendonRouting(),
        rate: float = 250.0,
        rate_filter: float = 0.02,
    ) -> None:
        LeafSystem.__init__(self)
        if not isinstance(model, PccModel) or model.extensible:
            raise ValueError("TendonStateEstimator needs an inextensible PccModel")
        require_instance("routing", routing, TendonRouting)
        require_int("routing.tendons_per_section", routing.tendons_per_section, 3)
        require_positive("rate", rate)
        require_positive("rate_filter", rate_filter)
        self.model, self.rate, self.rate_filter = model, float(rate), float(rate_filter)
        self.geometry = TendonGeometry(model, routing)
        self.routing = self.geometry.routing
        N, nq, nt = model.num_sections, model.nq, self.geometry.num_tendons
        self._spread = np.linalg.pinv(model.bend_map)
        self._tensions = self.DeclareVectorInputPort("tensions", nt)
        self._positions = self.DeclareVectorInputPort("motor_positions", nt)
        # bends (2N), filtered bend rate (2N), started (1)
        self.estimate_state = self.DeclareDiscreteState(BasicVector(np.zeros(4 * N + 1)))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.rate, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "state",
            2 * nq,
            self._calc_state,
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "bends",
            2 * N,
            lambda c, out: out.SetFromVector(self._held(c)[: 2 * N]),
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _held(self, context) -> np.ndarray:
        return context.get_discrete_state(self.estimate_state).CopyToVector()

    def _calc_state(self, context, output) -> None:
        N = self.model.num_sections
        held = self._held(context)
        q = self.model.constant_curvature(held[: 2 * N])
        output.SetFromVector(np.concatenate([q, self._spread @ held[2 * N : 4 * N]]))

    def bends_of(self, lengths: np.ndarray, start: np.ndarray) -> np.ndarray:
        """The section bends (2N) [rad] whose constant-curvature path lengths best match
        ``lengths``, by Gauss-Newton from ``start``."""
        bends = np.asarray(start, dtype=float).copy()
        for _ in range(GAUSS_NEWTON_STEPS):
            q = self.model.constant_curvature(bends)
            J = self.geometry.jacobian(q) @ self._spread
            step, *_ = np.linalg.lstsq(J, lengths - self.geometry.lengths(q), rcond=None)
            bends = bends + step
            pairs = bends.reshape(-1, 2)
            norm = np.hypot(pairs[:, 0], pairs[:, 1])
            over = norm > MAX_BEND
            pairs[over] *= (MAX_BEND / norm[over])[:, None]
            bends = pairs.ravel()
        return bends

    def _update(self, context, discrete_state) -> None:
        N = self.model.num_sections
        tensions = self._tensions.Eval(context)
        positions = self._positions.Eval(context)
        for port, value in ((self._tensions, tensions), (self._positions, positions)):
            if not np.all(np.isfinite(value)):
                raise system_error(self, f"input '{port.get_name()}' is not finite", context)
        held = self._held(context)
        last, rate, started = held[: 2 * N], held[2 * N : 4 * N], held[-1] > 0.5
        bends = self.bends_of(sensed_path_lengths(self.geometry, tensions, positions), last)
        if started:
            blend = 1.0 / (1.0 + self.rate * self.rate_filter)
            rate = rate + blend * ((bends - last) * self.rate - rate)
        discrete_state.get_mutable_vector(self.estimate_state).SetFromVector(
            np.concatenate([bends, rate, [1.0]])
        )


__all__ = ["GAUSS_NEWTON_STEPS", "TendonStateEstimator"]
