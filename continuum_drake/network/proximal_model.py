"""A proximal model for model-mediated teleoperation (2.4's unfelt proximal contact): a distal
contact bends the compliant arm's proximal section, which the distal half-plane model does not
show. The slave fits the proximal section's error (its tendon-length errors [m], command minus
reached, as the slave controller reports them) as a
linear function of the distal section's contact moment (``ProximalComplianceEstimator``); the
master predicts that error from the contact moment its rendered model implies where the master
is now, and displays it as the direct channel displays a slave error (``ProximalPrediction``),
without the delay. The model travels as the vector ``PROXIMAL_FIELDS``. docs/contact.md."""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from continuum_drake.errors import system_error
from continuum_drake.kinematics import tendon_jacobian
from continuum_drake.network.model_mediated import MODEL_SIZE
from continuum_drake.params import HAPTIC_RATE, HAPTOCT, HaptOctParams
from continuum_drake.pcc.model import PccModel
from continuum_drake.validation import (
    require,
    require_fields,
    require_int,
    require_positive,
    require_rate,
    require_time,
)

PROXIMAL_FIELDS = ("valid", "c_1u", "c_1v", "c_2u", "c_2v", "c_3u", "c_3v")
"""The proximal model as a vector: ``valid`` (1: fitted), then the compliance C (3 x 2, row
major) [m / N m]: the proximal section's three tendon-length errors (the slave controller's
``error``) = C f, f the distal section's contact moment (U, V) [N m]."""

PROXIMAL_SIZE = len(PROXIMAL_FIELDS)


@dataclass
class ProximalModelParams:
    """Settings of the proximal model (estimator on the slave, prediction on the master)."""

    section: int = 0
    """The section whose error is modelled (the OctArm's proximal one)."""
    contact_section: int = 2
    """The section whose contact moment causes it (the distal half-plane model's)."""
    period: float = 0.004
    """The estimator's update period [s] (the slave controller's 250 Hz)."""
    force_threshold: float = 0.02
    """Smallest contact moment [N m] (per joint, averaged over the section) fitted."""
    forgetting: float = 0.995
    """Per-update forgetting of the fit, in (0, 1]."""
    regularisation: float = 1e-4
    """Ridge term of the fit [(N m)^2]: directions the contact never pushed stay compliant 0."""
    min_samples: int = 25
    """Contact updates before the model is valid."""
    max_error: float = 0.02
    """Largest predicted proximal error displayed [m] (a safety bound)."""
    error_rate: float = 0.01
    """Largest rate of change of each displayed error [m/s]: a model update is no jolt."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_int("section", self.section, 0)
        require_int("contact_section", self.contact_section, 0)
        if self.section == self.contact_section:
            raise ValueError("section and contact_section must differ")
        require_time("period", self.period)
        require_positive("force_threshold", self.force_threshold)
        require("forgetting", self.forgetting, lambda x: 0 < x <= 1, "a number in (0, 1]")
        require_positive("regularisation", self.regularisation)
        require_int("min_samples", self.min_samples, 1)
        require_positive("max_error", self.max_error)
        require_positive("error_rate", self.error_rate)


def _section_moment(model: PccModel, section: int, tau: np.ndarray) -> np.ndarray:
    """A section's contact moment (U, V) [N m]: the mean of its joints' u and v components."""
    joints = np.flatnonzero(model.segment_section == section)
    return np.array([tau[model.u_index[joints]].mean(), tau[model.v_index[joints]].mean()])


class ProximalComplianceEstimator(LeafSystem):
    """The slave's fit of the proximal model.

    .. pydrake_system::

        name: ProximalComplianceEstimator
        input_ports:
        - slave_error
        - contact_forces
        output_ports:
        - proximal_model

    Every ``period``: f the ``contact_section``'s contact moment from ``contact_forces`` (nq)
    [N m], e the ``section``'s three entries of ``slave_error`` (3N [m], the slave controller's
    tendon-length errors, command minus reached). While |f| > ``force_threshold``: S_ff <-
    lambda S_ff + f f^T, S_ef <- lambda S_ef + e f^T and C = S_ef (S_ff + r I)^-1 (forgetting
    ridge least squares); valid after
    ``min_samples`` such updates. Free motion keeps the model (the compliance is the arm's). A
    non-finite input raises ``SimulationError`` naming the port."""

    def __init__(
        self, model: PccModel, params: ProximalModelParams = ProximalModelParams()
    ) -> None:
        LeafSystem.__init__(self)
        if not isinstance(model, PccModel):
            raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
        for name in ("section", "contact_section"):
            if getattr(params, name) >= model.num_sections:
                raise ValueError(
                    f"{name} {getattr(params, name)} out of range (the model has "
                    f"{model.num_sections} sections)"
                )
        self.model, self.params = model, params
        self._error = self.DeclareVectorInputPort("slave_error", 3 * model.num_sections)
        self._forces = self.DeclareVectorInputPort("contact_forces", model.nq)
        self._fit = self.DeclareDiscreteState(11)  # S_ff (2 x 2), S_ef (3 x 2), samples
        self._model = self.DeclareDiscreteState(PROXIMAL_SIZE)
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._update)
        self.DeclareStateOutputPort("proximal_model", self._model)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        error, tau = self._error.Eval(context), self._forces.Eval(context)
        for name, value in (("slave_error", error), ("contact_forces", tau)):
            if not np.all(np.isfinite(value)):
                raise system_error(self, f"input {name!r} is not finite", context, str(value))
        p = self.params
        f = _section_moment(self.model, p.contact_section, tau)
        if np.linalg.norm(f) <= p.force_threshold:
            return
        fit = context.get_discrete_state(self._fit).CopyToVector()
        e = error[3 * p.section : 3 * p.section + 3]
        S_ff = p.forgetting * fit[:4].reshape(2, 2) + np.outer(f, f)
        S_ef = p.forgetting * fit[4:10].reshape(3, 2) + np.outer(e, f)
        samples = fit[10] + 1
        state.get_mutable_vector(self._fit).SetFromVector(
            np.concatenate([S_ff.ravel(), S_ef.ravel(), [samples]])
        )
        if samples >= p.min_samples:
            C = S_ef @ np.linalg.inv(S_ff + p.regularisation * np.eye(2))
            state.get_mutable_vector(self._model).SetFromVector(np.concatenate([[1.0], C.ravel()]))


class ProximalPrediction(LeafSystem):
    """The master's prediction of the slave's proximal error, at the haptic rate.

    .. pydrake_system::

        name: ProximalPrediction
        input_ports:
        - model
        - proximal_model
        - cable_lengths
        output_ports:
        - section_error

    From the received half-plane ``model`` (``MODEL_FIELDS``: n, c, K) and the master's
    ``contact_section`` bends x (from its ``cable_lengths``, 3N [m], as ``ModelRenderer``
    reads them): the contact moment the slave would feel there, f = -K max(0, n . x - c) n
    [N m]; with a valid ``proximal_model``, ``section_error`` (3N tendon-length errors [m], zero
    but the ``section``'s) moves towards C f (its norm at most ``max_error``) at ``error_rate``
    at most: the slave error the direct
    channel would bring, without the delay. Route it to the master as the direct channel routes
    a slave error (``error_to_master``). A non-finite input raises ``SimulationError``."""

    def __init__(
        self,
        params: ProximalModelParams = ProximalModelParams(),
        device: HaptOctParams = HAPTOCT,
        rate: float = HAPTIC_RATE,
    ) -> None:
        LeafSystem.__init__(self)
        require_rate("rate", rate)
        for name in ("section", "contact_section"):
            if getattr(params, name) >= device.num_sections:
                raise ValueError(
                    f"{name} {getattr(params, name)} out of range (the device has "
                    f"{device.num_sections} sections)"
                )
        self.params, self._step = params, params.error_rate / rate
        self._inverse = np.linalg.inv(tendon_jacobian(device.cable_offset))
        n = 3 * device.num_sections
        self._model = self.DeclareVectorInputPort("model", MODEL_SIZE)
        self._proximal = self.DeclareVectorInputPort("proximal_model", PROXIMAL_SIZE)
        self._lengths = self.DeclareVectorInputPort("cable_lengths", n)
        self._error = self.DeclareDiscreteState(n)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
        self.DeclareStateOutputPort("section_error", self._error)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        model, proximal = self._model.Eval(context), self._proximal.Eval(context)
        lengths = self._lengths.Eval(context)
        for name, value in (
            ("model", model),
            ("proximal_model", proximal),
            ("cable_lengths", lengths),
        ):
            if not np.all(np.isfinite(value)):
                raise system_error(self, f"input {name!r} is not finite", context, str(value))
        p = self.params
        error = np.zeros(lengths.size)
        if model[0] > 0.5 and proximal[0] > 0.5:
            k = 3 * p.contact_section
            x = self._inverse @ lengths[k : k + 3]
            normal = model[1:3] / max(np.linalg.norm(model[1:3]), 1e-12)
            depth = max(0.0, normal @ x[:2] - model[3])
            e = proximal[1:7].reshape(3, 2) @ (-model[4] * depth * normal)
            size = np.linalg.norm(e)
            if size > p.max_error:
                e *= p.max_error / size
            error[3 * p.section : 3 * p.section + 3] = e
        previous = context.get_discrete_state(self._error).CopyToVector()
        error = previous + np.clip(error - previous, -self._step, self._step)
        state.get_mutable_vector(self._error).SetFromVector(error)


__all__ = [
    "PROXIMAL_FIELDS",
    "PROXIMAL_SIZE",
    "ProximalComplianceEstimator",
    "ProximalModelParams",
    "ProximalPrediction",
]
