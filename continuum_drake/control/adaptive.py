"""``AdaptiveFeedforward``: online estimates of every section's mass and stiffness by recursive
least squares on the PCC model's linear-in-parameters form (3.5, 5.2), and the feed-forward
they correct on the OctArm's muscle pressures or a Tendril's tendon tensions (docs/control.md)."""

import math
import sys
from dataclasses import replace
from typing import Union

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, values
from continuum_drake.control.actuator_inputs import (
    ActuatorInputs,
    actuator_inputs,
    require_scalar_support,
)
from continuum_drake.control.reaction_cancelling import MAX_CORRECTION_FRACTION
from continuum_drake.control_settings import AdaptiveParams
from continuum_drake.errors import require_bounded_inputs
from continuum_drake.linalg import solve_spd
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.model import MAX_MAGNITUDE
from continuum_drake.slave import MuscleParams, section_force_map
from continuum_drake.validation import require_positive


def section_scaled(model: PccModel, section: int, mass: float, stiffness: float) -> PccModel:
    """``model`` with section ``section``'s mass times ``mass`` and its stiffnesses (k_u, k_v,
    k_s) times ``stiffness``; the other sections as they are."""
    sections = list(model.sections)
    s = sections[section]
    sections[section] = replace(
        s, mass=s.mass * mass, k_u=s.k_u * stiffness, k_v=s.k_v * stiffness, k_s=s.k_s * stiffness
    )
    return PccModel(
        sections, model.segments_per_section, model.extensible, model.gravity, model.joint_placement
    )


WARMUP_FILTER_TIMES = 5.0
"""The estimates start after this many filter time constants."""


@TemplateSystem.define("AdaptiveFeedforward_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def AdaptiveFeedforward_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Per-section mass and stiffness estimated during execution, and the feed-forward
        they correct.

        .. pydrake_system::

            name: AdaptiveFeedforward
            input_ports:
            - state
            - pressures (or tensions)
            - command
            output_ports:
            - pressure_correction (or tension_correction)
            - estimates
            - fallback

        The dynamics (eq. 3.32) are linear in each section's mass scale a_i and stiffness
        scale b_i over the controller's ``model``:
        tau(p) - D qd = sum_i a_i [M_i(q) qdd + h_i(q, qd)] + sum_i b_i E_i(q), with M_i, h_i
        section i's part of the mass matrix and of C qd + G, E_i its part of K (q - q_rest),
        tau(u) the actuators' generalized force for the applied inputs u (``actuators``,
        ``ActuatorInputs``, name the ports: the muscles' pressures [Pa], ``MuscleParams`` for
        the OctArm's ``MuscleInputs``, or a Tendril's tendon tensions [N]). Every
        1/rate s, from ``state`` [q; qd] (2 nq; the loop's sensing), both sides are low-passed
        (``filter_time``; qdd is the derivative of the filtered qd) and, after
        ``WARMUP_FILTER_TIMES`` filter time constants, recursive least squares with forgetting
        (``memory``; rows in units of ``force_scale``) updates theta = (a, b) (2N). The
        feed-forward at the ``command`` ((U, V, s) per section, (U, V) if inextensible: the
        controller's held command) in its
        constant-curvature configuration q_c is tau_ff = sum_i (b_i - 1) E_i(q_c) +
        sum_i a_i G_i(q_c): the spring the PD's feed-forward misses and the weight it does not
        carry; as the inputs whose force gives it in the least-squares sense
        (``ActuatorInputs.correction``: the muscles' J^-T tau / c_p per section; tensions >= 0)
        it is the correction output, bounded to +-``MAX_CORRECTION_FRACTION`` of the inputs'
        range and to ``max_step_fraction`` of it per update. ``estimates`` (2N): the masses [kg] and
        the stiffness scales over the model (k_u, k_v, k_s together). An estimate outside
        [min_scale, max_scale] (or not finite) has diverged: ``fallback`` latches to 1.0, the
        correction returns to 0 at the rate limit (today's controller alone) and ``estimates`` hold
        their last bounded values. A non-finite input raises ``SimulationError`` naming the port."""

        def _construct(
            self,
            model: PccModel,
            actuators: Union[ActuatorInputs, MuscleParams, None] = None,
            rate: float = 250.0,
            params: AdaptiveParams = AdaptiveParams(),
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(model, PccModel):
                raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
            if not isinstance(params, AdaptiveParams):
                raise ValueError(f"params must be AdaptiveParams, got {type(params).__name__}")
            actuators = actuator_inputs(model, actuators)
            require_scalar_support("AdaptiveFeedforward", actuators, T)
            require_positive("rate", rate)
            self.model, self.actuators = model, actuators
            self.rate, self.params = float(rate), params
            N, nq = model.num_sections, model.nq
            self._h = h = 1.0 / self.rate
            self._alpha = h / (h + params.filter_time)
            self._warmup = math.ceil(WARMUP_FILTER_TIMES * params.filter_time / h)
            """Updates before the first estimate: the filters' start (rest values, no
            acceleration) would otherwise read as a wrong model."""
            self._forget = math.exp(-h / params.memory)
            # Section i's share of M and C qd + G: the model with its mass doubled, minus the
            # model (both are linear in each body's mass and inertia).
            self._heavier = [section_scaled(model, i, 2.0, 1.0) for i in range(N)]
            self._compiled = None
            if T == float:
                from continuum_drake.pcc.compiled import CompiledPccDynamics

                self._compiled = [CompiledPccDynamics(m) for m in (model, *self._heavier)]
            # Section i's part of K (q - q_rest): its joints' rows.
            S = section_force_map(model)
            self._section_joints = [
                np.any(S[:, 3 * i : 3 * i + 3] != 0, axis=1).astype(float) for i in range(N)
            ]
            # Row weights: axial rows [N] times the section length, so they weigh as moments.
            weight = np.ones(nq)
            if model.extensible:
                for i, sec in enumerate(model.sections):
                    weight[model.s_index[i]] = sec.length
            self._weight = weight
            span = actuators.upper - actuators.lower
            self._bound = MAX_CORRECTION_FRACTION * span
            self._max_step = params.max_step_fraction * span
            self._masses = np.array([s.mass for s in model.sections])
            nu = actuators.size
            self._state = self.DeclareVectorInputPort("state", 2 * nq)
            self._inputs = self.DeclareVectorInputPort(actuators.port, nu)
            width = 3 if model.extensible else 2
            self._command = self.DeclareVectorInputPort("command", width * N)
            # Discrete state: theta (2N), information matrix (2N x 2N), filtered qd (nq),
            # filtered h_i and E_i columns (nq x 2N), filtered tau(u) - D qd (nq), correction
            # (inputs), bounded theta (2N), fallback (1), updates so far (1, up to the warm-up).
            n = 2 * N
            self._sizes = [n, n * n, nq, nq * n, nq, nu, n, 1, 1]
            self._offsets = np.cumsum([0] + self._sizes)
            initial = np.concatenate(
                [
                    np.ones(n),
                    (np.eye(n) / params.initial_variance).ravel(),
                    np.zeros(nq),
                    np.zeros(nq * n),
                    np.zeros(nq),
                    np.zeros(nu),
                    np.ones(n),
                    [0.0],
                    [0.0],
                ]
            )
            self.adaptive_state = self.DeclareDiscreteState(BasicVector_[T](initial))
            """The one discrete-state group, laid out as ``state_layout()`` gives."""
            self.DeclarePeriodicDiscreteUpdateEvent(h, 0.0, self._update)
            self.DeclareVectorOutputPort(
                actuators.correction_port,
                nu,
                lambda c, out: out.SetFromVector(self._block(c, 5)),
                prerequisites_of_calc={self.xd_ticket()},
            )
            self.DeclareVectorOutputPort(
                "estimates",
                n,
                lambda c, out: out.SetFromVector(
                    self._block(c, 6) * np.concatenate([self._masses, np.ones(N)])
                ),
                prerequisites_of_calc={self.xd_ticket()},
            )
            self.DeclareVectorOutputPort(
                "fallback",
                1,
                lambda c, out: out.SetFromVector(self._block(c, 7)),
                prerequisites_of_calc={self.xd_ticket()},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other.model, other.actuators, other.rate, other.params, converter=converter
            )

        STATE_BLOCKS = (
            "theta",
            "information",
            "filtered_rate",
            "filtered_regressor",
            "filtered_force",
            "correction",
            "bounded_theta",
            "fallback",
            "updates",
        )
        """The blocks of ``adaptive_state``, in order."""

        def state_layout(self) -> dict[str, slice]:
            """{block name: slice of ``adaptive_state``} for the ``STATE_BLOCKS``."""
            o = self._offsets
            return {
                name: slice(int(o[k]), int(o[k + 1])) for k, name in enumerate(self.STATE_BLOCKS)
            }

        def _block(self, context, k):
            x = context.get_discrete_state(self.adaptive_state).CopyToVector()
            return x[self._offsets[k] : self._offsets[k + 1]]

        def _mass_and_bias(self, k, q, qd):
            """M and C qd + G of model k (0: the model, 1 + i: section i's mass doubled)."""
            if self._compiled is not None:
                return self._compiled[k].mass_and_bias(np.asarray(q, float), np.asarray(qd, float))
            m = self.model if k == 0 else self._heavier[k - 1]
            bias = m.inverse_dynamics(q, qd, 0 * qd) - m.elastic_forces(q) - m.damping_forces(qd)
            return m.mass_matrix(q), bias

        def section_terms(self, q: np.ndarray, qd: np.ndarray) -> tuple[list, list, list]:
            """([M_i], [h_i], [E_i]) per section at (q, qd): section i's part of the mass matrix
            (nq, nq), of C qd + G (nq) and of K (q - q_rest) (nq)."""
            M0, h0 = self._mass_and_bias(0, q, qd)
            Ms, hs = [], []
            for i in range(self.model.num_sections):
                Mi, hi = self._mass_and_bias(1 + i, q, qd)
                Ms.append(Mi - M0)
                hs.append(hi - h0)
            E = self.model.elastic_forces(q)
            return Ms, hs, [E * rows for rows in self._section_joints]

        def feedforward(self, theta: np.ndarray, command: np.ndarray) -> np.ndarray:
            """The correction of the inputs at the section ``command`` for scales ``theta``
            (2N), before the bound and the rate limit."""
            m, N, a = self.model, self.model.num_sections, self.actuators
            q = m.constant_curvature(command)
            _, hs, Es = self.section_terms(q, 0.0 * q)  # at rest, h_i is G_i
            tau = sum(theta[i] * hs[i] + (theta[N + i] - 1.0) * Es[i] for i in range(N))
            x = np.concatenate([q, 0.0 * q])
            return a.correction(x, a.rest, tau, np.arange(m.nq), np.arange(a.size))

        def _update(self, context, discrete_state):
            m, N, nq = self.model, self.model.num_sections, self.model.nq
            x = self._state.Eval(context)
            inputs = self._inputs.Eval(context)
            command = self._command.Eval(context)
            require_bounded_inputs(
                self,
                context,
                {"state": x, self.actuators.port: inputs, "command": command},
                MAX_MAGNITUDE,
            )
            s = context.get_discrete_state(self.adaptive_state).CopyToVector()
            o, n = self._offsets, 2 * N
            theta = s[o[0] : o[1]]
            info = s[o[1] : o[2]].reshape(n, n)
            qd_f = s[o[2] : o[3]]
            phi_f = s[o[3] : o[4]].reshape(nq, n)
            y_f = s[o[4] : o[5]]
            held = s[o[5] : o[6]]
            bounded = s[o[6] : o[7]]
            fallback = values(s[o[7] : o[8]])[0] > 0.5
            updates = values(s[o[8] : o[9]])[0]
            q, qd = x[:nq], x[nq:]
            Ms, hs, Es = self.section_terms(q, qd)
            y = self.actuators.force(x, inputs) - m.damping * qd
            phi = np.stack([*hs, *Es], axis=1)
            if updates < 0.5:
                qd_f, phi_f, y_f = qd, phi, y
            a = self._alpha
            qd_f = qd_f + a * (qd - qd_f)
            phi_f = phi_f + a * (phi - phi_f)
            y_f = y_f + a * (y - y_f)
            qdd_f = (qd - qd_f) / self.params.filter_time
            regressor = phi_f.copy()
            for i in range(N):
                regressor[:, i] = regressor[:, i] + Ms[i] @ qdd_f
            if updates >= self._warmup:  # the filters have forgotten their start
                w = self._weight / self.params.force_scale
                A = w[:, None] * regressor
                r = w * (y_f - regressor @ theta)
                info = self._forget * info + A.T @ A
                # Keep the information bounded below (no wind-up of the gain without excitation).
                floor = (1.0 - self._forget) / self.params.initial_variance
                info = info + floor * np.eye(n)
                theta = theta + solve_spd(info, A.T @ r)
                info = 0.5 * (info + info.T)
            scale = values(theta)
            within = bool(
                np.all(np.isfinite(scale))
                and np.all(scale >= self.params.min_scale)
                and np.all(scale <= self.params.max_scale)
            )
            if within and not fallback:
                bounded = theta
                target = np.clip(self.feedforward(theta, command), -self._bound, self._bound)
            else:
                fallback = True
                target = 0.0 * held
            step = np.clip(target - held, -self._max_step, self._max_step)
            discrete_state.get_mutable_vector(self.adaptive_state).SetFromVector(
                np.concatenate(
                    [
                        theta if within else bounded,
                        info.ravel(),
                        qd_f,
                        phi_f.ravel(),
                        y_f,
                        held + step,
                        bounded,
                        [1.0 if fallback else 0.0],
                        [min(updates + 1.0, self._warmup)],
                    ]
                )
            )

    return Impl


AdaptiveFeedforward = AdaptiveFeedforward_[None]
"""AdaptiveFeedforward(model, actuators=MuscleParams(), rate=250, params=AdaptiveParams()): see
``AdaptiveFeedforward_``."""

__all__ = [
    "WARMUP_FILTER_TIMES",
    "AdaptiveFeedforward",
    "AdaptiveFeedforward_",
    "AdaptiveParams",
    "section_scaled",
]
