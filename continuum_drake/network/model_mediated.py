"""Model-mediated teleoperation (Mitra and Niemeyer 2008; Xu et al. 2016): the slave estimates a
model of what it touches and sends the model; the master renders the model locally at its own
rate, so the loop closed through the delay carries only model updates.

The model is a half-plane in one section's bending coordinates (U, V) [rad] (the summed joint
angles, which the master's bends equal one to one, 2.2.7): the section may not bend beyond
n . (U, V) = c, and pushing past it by p [rad] costs a restoring moment K p [N m] along -n.
``EnvironmentEstimator`` (slave side) fits n, c and K recursively to the contact moments it
measures; ``ModelRenderer`` (master side) turns the received model into a virtual bound of the
impedance display, as experiment 2's known obstacle, at the haptic rate. The model travels as the
vector ``MODEL_FIELDS``.
"""

import math
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, sqrt, values
from continuum_drake.kinematics import tendon_jacobian
from continuum_drake.params import HAPTIC_RATE, HAPTOCT, HaptOctParams
from continuum_drake.validation import (
    require,
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
    require_rate,
    require_time,
)

if TYPE_CHECKING:
    from continuum_drake.haptoct import DeviceDynamics

MODEL_FIELDS = (
    "valid",
    "normal_u",
    "normal_v",
    "offset",
    "stiffness",
    "offset_sigma",
    "stiffness_sigma",
)
"""The environment model as a vector: ``valid`` (1: a model, 0: no contact model), the unit
normal (U, V), the offset c [rad], the stiffness K [N m/rad] and the standard deviations of c and
K."""

MODEL_SIZE = len(MODEL_FIELDS)


@dataclass
class EstimatorParams:
    """Settings of ``EnvironmentEstimator``."""

    section: int = 2
    """The section whose contact is modelled (default the distal one of the OctArm)."""
    period: float = 0.004
    """Update period [s] (the slave controller's 250 Hz)."""
    force_threshold: float = 0.02
    """Smallest contact moment [N m] (per joint, averaged over the section's joints) taken as
    contact; smaller ones are measurement noise or free motion."""
    estimated_force_threshold: float = 0.1
    """``force_threshold`` when the contact forces are a contact estimator's (``sensing:
    estimated``), above its readings in free motion [N m]."""
    forgetting: float = 0.995
    """Per-update forgetting factor of the normal and stiffness fits, in (0, 1] (0.995 at
    250 Hz: they follow an environment that changes over about 0.8 s)."""
    episode_forgetting: float = 0.5
    """Weight kept by the earlier contact onsets when a new one arrives, in [0, 1) (0: the
    boundary is the latest onset)."""
    min_samples: int = 10
    """Contact updates before a model is first declared valid."""
    onset_sigma_floor: float = 0.005
    """Smallest standard deviation reported for the boundary [rad] (one onset tells no spread)."""
    stale_time: float = 0.5
    """Free motion [s] commanded more than ``stale_margin`` beyond the modelled boundary
    invalidates the model: the obstacle has moved away."""
    stale_margin: float = 0.01
    """[rad]"""

    def __post_init__(self):
        require_fields(self)
        require_int("section", self.section, 0)
        require_time("period", self.period)
        require_positive("force_threshold", self.force_threshold)
        require_positive("estimated_force_threshold", self.estimated_force_threshold)
        require("forgetting", self.forgetting, lambda x: 0 < x <= 1, "a number in (0, 1]")
        require(
            "episode_forgetting",
            self.episode_forgetting,
            lambda x: 0 <= x < 1,
            "a number in [0, 1)",
        )
        require_int("min_samples", self.min_samples, 1)
        require_positive("onset_sigma_floor", self.onset_sigma_floor)
        require_time("stale_time", self.stale_time)
        require_nonnegative("stale_margin", self.stale_margin)


@dataclass
class RendererParams:
    """Settings of ``ModelRenderer``."""

    section: int = 2
    """The master section the model acts on."""
    passivity_fraction: float = 0.5
    """The rendered stiffness as a fraction of the largest passive one at the haptic rate
    (Colgate and Schenkel: K < 2 b / T with the device's axial damping b shared by 3 cables)."""
    blend_time: float = 0.2
    """Time [s] over which a model appearing or vanishing fades in or out."""
    offset_rate: float = 0.5
    """Largest speed [rad/s] at which the rendered offset follows a new model's (and the normal
    turns)."""
    contact_depth: float = 0.03
    """How far beyond the modelled boundary [rad] the wall is rendered: the master then holds
    the slave in light contact, which delivers the operator's force and keeps the model fresh."""
    force_limit: float = 8.0
    """Largest rendered cable force [N] (the impedance's force limit)."""
    force_step: float = 0.1
    """Largest change of a rendered cable force within any 1 ms, as a fraction of
    ``force_limit``."""
    drift_tolerance: float = 0.02
    """Master-slave mismatch [rad] along the model's normal that is tracking error, not drift."""
    drift_gain: float = 1.0
    """Fraction of the drift beyond the tolerance by which the rendered wall moves towards
    the slave's position (0: no drift correction)."""
    drift_limit: float = 0.1
    """Largest drift correction [rad]."""

    def __post_init__(self):
        require_fields(self)
        require_int("section", self.section, 0)
        require(
            "passivity_fraction",
            self.passivity_fraction,
            lambda x: 0 < x <= 1,
            "a number in (0, 1]",
        )
        require_time("blend_time", self.blend_time)
        require_rate("offset_rate", self.offset_rate)
        require_positive("force_limit", self.force_limit)
        require("force_step", self.force_step, lambda x: 1e-6 <= x <= 1, "a fraction in [1e-6, 1]")
        require_nonnegative("contact_depth", self.contact_depth)
        require_nonnegative("drift_tolerance", self.drift_tolerance)
        require_nonnegative("drift_gain", self.drift_gain)
        require_nonnegative("drift_limit", self.drift_limit)


def passive_bound_gain(
    device: HaptOctParams = HAPTOCT,
    dynamics: Optional["DeviceDynamics"] = None,
    rate: float = HAPTIC_RATE,
) -> float:
    """Largest passive bound gain [N/rad] at the haptic rate: a bound of gain g pulls each cable
    with g / d per metre of its extra length (d the cable offset), and a cable wall is passive
    below 2 b / T (b: a third of the device's axial damping)."""
    from continuum_drake.haptoct import DeviceDynamics

    dynamics = DeviceDynamics() if dynamics is None else dynamics
    return 2.0 * (dynamics.axial_damping / 3.0) * rate * device.cable_offset


def _unit(u, v):
    norm = sqrt(u * u + v * v)
    return u / norm, v / norm


@TemplateSystem.define("EnvironmentEstimator_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def EnvironmentEstimator_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The slave's estimate of the environment it touches, as a half-plane in one section's
        bending coordinates.

        .. pydrake_system::

            name: EnvironmentEstimator
            input_ports:
            - command
            - contact_forces
            output_ports:
            - model

        ``command`` (3N) is the section configuration the slave is commanded to (U, V [rad], s [m]
        per section: the master's, as it arrives); ``contact_forces`` (nq) the generalized
        contact forces on the slave (a joint-torque estimate; in simulation ``PlanarSurface``'s
        ``generalized_force``). The model is of the environment as the master meets it through the
        slave: contact against the commanded bends, the slave's own compliance included (under
        contact the arm's other sections give way and its muscles saturate, so neither the reached
        bends nor a force-position line locate the obstacle well; where contact begins does).

        Every ``period`` s the section's contact moment f (the mean of its joints' u and v
        components [N m]) and commanded bends x = (U, V) are read; |f| > ``force_threshold`` is
        contact. The normal n is the forgetting-weighted mean direction of -f. The boundary c is
        the weighted mean of the contact onsets z = n . x (the first contact update of each
        contact episode; earlier ones keep ``episode_forgetting`` of their weight), its sigma
        their weighted spread (at least ``onset_sigma_floor``); during contact at z < c the
        boundary moves to z at once (the obstacle came nearer: master and slave stay
        consistent). The stiffness K [N m/rad] is the forgetting least-squares slope of |f| over
        z - c, with sigma_K from its residuals. The ``model`` (``MODEL_FIELDS``) is valid after
        ``min_samples`` contact updates, and becomes invalid (the fit restarts) after
        ``stale_time`` of free motion commanded more than ``stale_margin`` beyond c. Without
        contact it is "no contact model" (valid 0). It never uses the true surface.
        """

        def _construct(self, model, params=EstimatorParams(), converter=None):
            LeafSystem_[T].__init__(self, converter)
            from continuum_drake.pcc import PccModel

            if not isinstance(model, PccModel):
                raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
            if not isinstance(params, EstimatorParams):
                raise ValueError("params must be an EstimatorParams")
            if params.section >= model.num_sections:
                raise ValueError(
                    f"section {params.section} out of range (the model has {model.num_sections})"
                )
            self.model, self.params = model, params
            n = model.segments_per_section
            joints = list(range(params.section * n, (params.section + 1) * n))
            self._u, self._v = model.u_index[joints], model.v_index[joints]
            self._k = 3 * params.section
            self._command = self.DeclareVectorInputPort("command", 3 * model.num_sections)
            self._forces = self.DeclareVectorInputPort("contact_forces", model.nq)
            self.fit_state = self.DeclareDiscreteState(
                BasicVector_[T](np.zeros(len(self.FIT_FIELDS)))
            )
            """Discrete-state group of the fit (``FIT_FIELDS``)."""
            self.model_state = self.DeclareDiscreteState(BasicVector_[T](np.zeros(MODEL_SIZE)))
            """Discrete-state group of the ``model`` output (``MODEL_FIELDS``)."""
            self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._update)
            self.DeclareStateOutputPort("model", self.model_state)

        FIT_FIELDS = (
            "normal_sum_u",
            "normal_sum_v",
            "onset_weight",
            "onset_mean",
            "onset_square",
            "slope_num",
            "slope_den",
            "residual_square",
            "samples",
            "in_contact",
            "stale_since",
        )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, other.params, converter=converter)

        def _update(self, context, discrete_state):
            command = self._command.Eval(context)
            tau = self._forces.Eval(context)
            for name, value in (("command", command), ("contact_forces", tau)):
                if not all_finite(value):
                    raise ValueError(
                        f"EnvironmentEstimator input port '{name}' is not finite at t = "
                        f"{values(context.get_time())}"
                    )
            U, V = command[self._k], command[self._k + 1]
            fu, fv = sum(tau[self._u]) / len(self._u), sum(tau[self._v]) / len(self._v)
            su, sv, w, mean, square, num, den, res2, samples, in_contact, stale = (
                context.get_discrete_state(self.fit_state).CopyToVector()
            )
            m = context.get_discrete_state(self.model_state).CopyToVector()
            p, t = self.params, context.get_time()
            magnitude = sqrt(fu * fu + fv * fv)
            if values(magnitude) > p.force_threshold:
                lam = p.forgetting
                su, sv = lam * su - fu, lam * sv - fv
                nu, nv = _unit(su, sv)
                z = nu * U + nv * V
                if values(in_contact) < 0.5:  # a contact onset
                    keep = p.episode_forgetting if values(w) > 0 else 0.0
                    w, mean, square = keep * w + 1.0, keep * w * mean + z, keep * w * square + z * z
                    mean, square = mean / w, square / w
                elif values(z) < values(
                    mean
                ):  # pushed nearer during contact: the obstacle came closer
                    mean, square = z, square - values(mean) ** 2 + z * z
                depth = z - mean
                if values(depth) > 0:
                    num, den = lam * num + magnitude * depth, lam * den + depth * depth
                K = num / den if values(den) > 1e-12 else 0.0 * num
                res2 = (
                    lam * res2
                    + (1 - lam) * (magnitude - K * (depth if values(depth) > 0 else 0.0)) ** 2
                )
                samples, in_contact, stale = samples + 1, 1.0 + 0.0 * samples, -1.0 + 0.0 * stale
                if values(samples) >= p.min_samples and values(K) > 0:
                    spread = square - mean * mean
                    sigma_c = sqrt(
                        (spread if values(spread) > 0 else 0.0 * spread) + p.onset_sigma_floor**2
                    )
                    sigma_K = sqrt(res2 / den)
                    m = np.array([1.0 + 0.0 * K, nu, nv, mean, K, sigma_c, sigma_K])
            else:
                in_contact = 0.0 * in_contact
                if values(m[0]) > 0.5:
                    beyond = values(m[1] * U + m[2] * V - m[3]) > p.stale_margin
                    if not beyond:
                        stale = -1.0 + 0.0 * stale
                    elif values(stale) < 0:
                        stale = t + 0.0 * stale
                    elif values(t - stale) >= p.stale_time:  # the obstacle has gone: start again
                        su, sv, w, mean, square, num, den, res2, samples, stale = (
                            0.0 * su,
                        ) * 9 + (-1.0 + 0.0 * stale,)
                        m = np.concatenate([[0.0 * m[0]], m[1:]])
            discrete_state.get_mutable_vector(self.fit_state).SetFromVector(
                np.array([su, sv, w, mean, square, num, den, res2, samples, in_contact, stale])
            )
            discrete_state.get_mutable_vector(self.model_state).SetFromVector(m)

    return Impl


EnvironmentEstimator = EnvironmentEstimator_[None]


@TemplateSystem.define("ModelRenderer_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def ModelRenderer_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The master's local rendering of a received environment model, at the haptic rate.

        .. pydrake_system::

            name: ModelRenderer
            input_ports:
            - model
            - cable_lengths
            - slave_error
            output_ports:
            - cable_forces
            - rendered_model

        ``model`` (``MODEL_FIELDS``, held between packets) as sent by ``EnvironmentEstimator``;
        ``cable_lengths`` (3N [m]) the device's; ``slave_error`` (2) the slave section's command
        minus its reached (U, V) [rad], computed at the slave and as last reported; ``cable_forces``
        (3N [N]) what to add to the device's tensions. Every tick the rendered model moves towards
        the received one, its wall ``contact_depth`` beyond the modelled boundary: its weight alpha
        in [0, 1] fades in or out over ``blend_time``, its normal and offset c move at
        ``offset_rate``; a penetration p = n . (u, v) - c > 0 of the master section pulls each of
        its cables with alpha g p max(0, dl_k/dp) / d (the bound law of experiment 2), g the passive
        gain times ``passivity_fraction``, limited to [0, ``force_limit``], and no force changes by
        more than ``force_step`` force_limit in any 1 ms. Drift correction: while the wall holds the
        master (at it, forces below 90% of the limit: an operator who overpowers the wall is not
        drift) and the slave reports itself short of its own command by more than
        ``drift_tolerance`` along n (something nearer than the model blocks it, so master and slave
        drift apart; the slave computes the error itself, so transport delay is not taken for
        drift), the rendered wall moves nearer by ``drift_gain`` times the excess, at most
        ``drift_limit`` (never deeper: a receding obstacle is the estimator's to find). The gain g
        is ``passivity_fraction`` of ``passive_bound_gain(device, dynamics, rate)``.
        ``rendered_model`` (4): [alpha, n_u, n_v, c].
        """

        def _construct(
            self,
            params=RendererParams(),
            device=HAPTOCT,
            rate=HAPTIC_RATE,
            gain=None,
            dynamics=None,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(params, RendererParams):
                raise ValueError("params must be a RendererParams")
            if params.section >= device.num_sections:
                raise ValueError(
                    f"section {params.section} out of range (the device has {device.num_sections})"
                )
            require_positive("rate", rate)
            self.params, self.device, self.rate, self.dynamics = params, device, rate, dynamics
            self.gain = (
                passive_bound_gain(device, dynamics, rate) * params.passivity_fraction
                if gain is None
                else gain
            )
            require_positive("gain", self.gain)
            self.d = device.cable_offset
            J = tendon_jacobian(self.d)
            self._J = J
            self._inverse = np.linalg.inv(J)
            self.n = 3 * device.num_sections
            self._k = 3 * params.section
            self._model = self.DeclareVectorInputPort("model", MODEL_SIZE)
            self._lengths = self.DeclareVectorInputPort("cable_lengths", self.n)
            self._slave = self.DeclareVectorInputPort("slave_error", 2)
            self.forces_state = self.DeclareDiscreteState(BasicVector_[T](np.zeros(self.n)))
            """Discrete-state group of the rendered cable forces [N] (3N)."""
            self.rendered_state = self.DeclareDiscreteState(
                BasicVector_[T](np.array([0.0, 1.0, 0.0, 0.0]))
            )
            """Discrete-state group of the rendered model: [alpha, n_u, n_v, c]."""
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
            self.DeclareStateOutputPort("cable_forces", self.forces_state)
            self.DeclareStateOutputPort("rendered_model", self.rendered_state)
            # Any 1 ms window holds at most ceil(1 ms * rate) updates.
            self._max_step = (
                params.force_step * params.force_limit / max(1, math.ceil(1e-3 * rate - 1e-9))
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.params,
                other.device,
                other.rate,
                other.gain,
                other.dynamics,
                converter=converter,
            )

        def _update(self, context, discrete_state):
            model = self._model.Eval(context)
            lengths = self._lengths.Eval(context)
            slave = self._slave.Eval(context)
            for name, value in (
                ("model", model),
                ("cable_lengths", lengths),
                ("slave_error", slave),
            ):
                if not all_finite(value):
                    raise ValueError(
                        f"ModelRenderer input port '{name}' is not finite at t = "
                        f"{values(context.get_time())}"
                    )
            p, h = self.params, 1.0 / self.rate
            alpha, nu, nv, c = context.get_discrete_state(self.rendered_state).CopyToVector()
            previous = context.get_discrete_state(self.forces_state).CopyToVector()
            k = self._k
            x = self._inverse @ lengths[k : k + 3]
            valid = values(model[0]) > 0.5
            if valid:
                target_u, target_v = _unit(model[1], model[2])
                target_c = model[3] + p.contact_depth
                # Drift correction: the master holds at the wall while the slave is blocked short
                # of its command.
                master_z = target_u * x[0] + target_v * x[1]
                lag = target_u * slave[0] + target_v * slave[1]
                held = values(previous).max() < 0.9 * p.force_limit
                if (
                    p.drift_gain > 0
                    and held
                    and values(master_z - target_c) > -p.drift_tolerance
                    and values(lag) > p.drift_tolerance
                ):
                    target_c = target_c - min(
                        p.drift_limit, p.drift_gain * values(lag - p.drift_tolerance)
                    )
                if values(alpha) <= 0:  # a first model: take its geometry at once, then fade in
                    nu, nv, c = target_u, target_v, target_c
                step = p.offset_rate * h
                c = c + np.clip(values(target_c - c), -step, step) + 0.0 * target_c
                du, dv = target_u - nu, target_v - nv
                distance = sqrt(du * du + dv * dv + 1e-30)
                scale = min(1.0, step / values(distance))
                nu, nv = _unit(nu + scale * du, nv + scale * dv)
                alpha = min(1.0, values(alpha) + h / p.blend_time) + 0.0 * alpha
            else:
                alpha = max(0.0, values(alpha) - h / p.blend_time) + 0.0 * alpha
            penetration = nu * x[0] + nv * x[1] - c
            target = np.zeros(self.n) + 0.0 * penetration
            if values(penetration) > 0 and values(alpha) > 0:
                pulls = self._J[:, 0] * nu + self._J[:, 1] * nv
                pulls = np.array([pk if values(pk) > 0 else 0.0 * pk for pk in pulls]) / self.d
                target[k : k + 3] = np.array(
                    [
                        min(values(f), p.force_limit) + 0.0 * f if values(f) > p.force_limit else f
                        for f in alpha * self.gain * penetration * pulls
                    ]
                )
            change = target - previous
            step = self._max_step
            change = np.array(
                [
                    ci
                    if abs(values(ci)) <= step
                    else (step if values(ci) > 0 else -step) + 0.0 * ci
                    for ci in change
                ]
            )
            discrete_state.get_mutable_vector(self.forces_state).SetFromVector(previous + change)
            discrete_state.get_mutable_vector(self.rendered_state).SetFromVector(
                np.array([alpha, nu, nv, c])
            )

    return Impl


ModelRenderer = ModelRenderer_[None]


__all__ = [
    "MODEL_FIELDS",
    "MODEL_SIZE",
    "EstimatorParams",
    "RendererParams",
    "passive_bound_gain",
    "EnvironmentEstimator",
    "EnvironmentEstimator_",
    "ModelRenderer",
    "ModelRenderer_",
]
