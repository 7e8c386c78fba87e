"""What the model-based controllers need of a robot's actuators (``ActuatorInputs``), and the
OctArm's (``MuscleInputs``); a Tendril's are ``tendons.TensionInputs`` (docs/control.md)."""

from typing import Protocol, Union, runtime_checkable

import numpy as np

from continuum_drake.control_settings import MpcParams
from continuum_drake.pcc import PccModel
from continuum_drake.slave import MuscleParams, muscle_actuation_map, section_force_map


def section_projection(model: PccModel, joints: np.ndarray) -> np.ndarray:
    """P with P tau the section forces (U, V[, s] of each section acting on ``joints``) that
    best give the generalized force tau on ``joints`` (least squares, pinv of
    ``slave.section_force_map``'s rows): a correction matches these, not each joint, which
    the actuators cannot set one by one."""
    S = section_force_map(model)[joints]
    return np.linalg.pinv(S[:, np.any(S != 0, axis=0)])


@runtime_checkable
class ActuatorInputs(Protocol):
    """A robot's actuators as the controllers of ``control`` see them: ``port`` (the inputs'
    name, e.g. "pressures") and ``correction_port`` (a feed-forward's, e.g.
    "pressure_correction"), ``model``, ``size``, the box [``lower``, ``upper``], the ``rest``
    inputs, whether the force ``depends_on_state``, each section's own inputs
    (``section_inputs``), and ``max_rate``, ``force``, ``force_map``, ``holding`` and
    ``correction`` (``MuscleInputs``; ``tendons.TensionInputs``)."""

    port: str
    correction_port: str
    model: PccModel
    size: int
    lower: float
    upper: float
    rest: np.ndarray
    depends_on_state: bool
    section_inputs: list

    def max_rate(self, params: MpcParams) -> float: ...

    def force(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def force_map(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def holding(self, q: np.ndarray, statics: np.ndarray) -> np.ndarray: ...

    def correction(
        self, x: np.ndarray, u: np.ndarray, tau: np.ndarray, joints: np.ndarray, inputs: np.ndarray
    ) -> np.ndarray: ...


class MuscleInputs:
    """The OctArm's actuators: its 3N muscle pressures [Pa] in [0, p_max],
    tau = D p + y0 (``slave.muscle_actuation_map``)."""

    port = "pressures"
    correction_port = "pressure_correction"
    depends_on_state = False

    def __init__(self, model: PccModel, muscles: MuscleParams = MuscleParams()) -> None:
        if not isinstance(model, PccModel) or not model.extensible:
            raise ValueError("MuscleInputs needs an extensible PccModel (the OctArm's)")
        if not isinstance(muscles, MuscleParams):
            raise ValueError(f"muscles must be MuscleParams, got {type(muscles).__name__}")
        self.model, self.muscles = model, muscles
        self.size = 3 * model.num_sections
        self.lower, self.upper = 0.0, muscles.p_max
        self.rest = np.full(self.size, muscles.p_rest)
        self.section_inputs = [np.arange(3 * i, 3 * i + 3) for i in range(model.num_sections)]
        self._D, self._y0 = muscle_actuation_map(model, muscles)
        self._hold = np.linalg.pinv(self._D)
        self._corrections = {}

    def max_rate(self, params: MpcParams) -> float:
        """Largest change [Pa/s]."""
        return params.max_pressure_rate

    def force(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The generalized force (nq) of pressures u."""
        return self._D @ u + self._y0

    def force_map(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """d force / d u (nq, 3N)."""
        return self._D

    def holding(self, q: np.ndarray, statics: np.ndarray) -> np.ndarray:
        """The pressures whose force best balances ``statics`` (E + G at q), in the box."""
        return np.clip(self._hold @ (statics - self._y0), self.lower, self.upper)

    def correction(
        self, x: np.ndarray, u: np.ndarray, tau: np.ndarray, joints: np.ndarray, inputs: np.ndarray
    ) -> np.ndarray:
        """The pressure change (3N) [Pa], on ``inputs`` only, whose force best gives ``tau`` on
        ``joints`` as section forces (``section_projection``; least squares; linear, so it keeps
        AutoDiffXd derivatives)."""
        key = (tuple(joints), tuple(inputs))
        if key not in self._corrections:
            P = section_projection(self.model, joints)
            self._corrections[key] = np.linalg.pinv(P @ self._D[np.ix_(joints, inputs)]) @ P
        tau = np.asarray(tau)
        du = np.zeros(self.size) if tau.dtype != object else np.full(self.size, 0.0 * tau[0])
        du[inputs] = self._corrections[key] @ tau[joints]
        return du


def actuator_inputs(
    model: PccModel, actuators: Union[ActuatorInputs, MuscleParams, None]
) -> ActuatorInputs:
    """``actuators`` of ``model`` as ``ActuatorInputs``: MuscleParams (or None: the defaults)
    become the OctArm's ``MuscleInputs``; ``ValueError`` when they act on another model."""
    if actuators is None or isinstance(actuators, MuscleParams):
        return MuscleInputs(model, MuscleParams() if actuators is None else actuators)
    return require_actuator_inputs(model, actuators)


def require_actuator_inputs(model: PccModel, actuators: ActuatorInputs) -> ActuatorInputs:
    """``actuators``, checked: ``ActuatorInputs`` acting on ``model`` (``ValueError``
    otherwise)."""
    if not isinstance(actuators, ActuatorInputs):
        raise ValueError(
            "actuators must be ActuatorInputs (control.MuscleInputs, tendons.TensionInputs; "
            f"MuscleParams where a controller takes them), got {type(actuators).__name__}"
        )
    if actuators.model is not model:
        raise ValueError("actuators must act on model (the same PccModel)")
    return actuators


def require_scalar_support(system_name: str, actuators: ActuatorInputs, scalar: type) -> None:
    """``ValueError`` when ``actuators`` compute in float only and the system is built for
    another scalar type (a conversion to AutoDiffXd or Expression)."""
    if scalar is not float and getattr(actuators, "float_only", False):
        raise ValueError(
            f"{system_name} on {type(actuators).__name__} runs in float only (their force is a "
            f"compiled kernel): it does not convert to {scalar.__name__}"
        )


__all__ = [
    "ActuatorInputs",
    "MuscleInputs",
    "actuator_inputs",
    "require_actuator_inputs",
    "require_scalar_support",
    "section_projection",
]
