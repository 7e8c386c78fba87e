"""The HaptOct master (2.2): device, operator's hand, impedance display, master kinematics.

Coordinates. The device is three continuum sections, each described by Allen (u, v, s)
(2.1) and measured by three cables at radius d (``HaptOctParams.cable_offset``) whose
lengths follow eq. 2.6-2.8. A cable can only pull: its tension F >= 0 opposes that cable's
extension, i.e. acts on the section as the generalized force -J(d)^T F, J the tendon Jacobian.

Rates. The device and its impedance display run at the on-board rate (2.5 kHz, 2.2.5) as
periodic discrete systems: the device's low inertia and heavy (friction) damping are
integrated there by semi-implicit Euler, which is unconditionally stable for the damping.
"""

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake import symbolic
from pydrake.symbolic import Expression
from pydrake.systems.framework import BasicVector_, Context, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import (
    SYMBOLIC_SCALARS,
    SYSTEM_SCALARS,
    all_finite,
    as_expression,
    differs,
    floor_at,
    numeric_value,
    values,
)
from continuum_drake.errors import system_error
from continuum_drake.kinematics import allen_from_tendons, block_tendon_jacobian, tendon_jacobian
from continuum_drake.params import HAPTIC_RATE, HAPTOCT, HaptOctParams, SectionParams
from continuum_drake.validation import (
    require,
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
    require_rate,
)


@dataclass
class DeviceDynamics:
    """Low inertia and friction-like damping of each HaptOct section (chosen values)."""

    bend_inertia: float = 7e-5
    """Inertia of a section about its bending axes [kg m^2] (20 g, 10 cm: m L^2 / 3)."""
    axial_mass: float = 0.02
    """Moving mass along a section's length [kg]."""
    bend_damping: float = 0.3
    """Damping on bending rates [N m s/rad] (friction holds the shape, 2.2.1)."""
    axial_damping: float = 50.0
    """Damping on extension rate [N s/m]."""

    def __post_init__(self):
        require_fields(self)
        for name in ("bend_inertia", "axial_mass", "bend_damping", "axial_damping"):
            require_positive(name, getattr(self, name))


@TemplateSystem.define("HaptOctDevice_", scope=sys.modules[__name__], T_list=SYMBOLIC_SCALARS)
def HaptOctDevice_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The HaptOct's 3-section, 9-cable continuum interface.

        .. pydrake_system::

            name: HaptOctDevice
            input_ports:
            - operator_force
            - cable_forces
            output_ports:
            - cable_lengths
            - configuration
            - velocity

        ``operator_force`` (3N): generalized force of the hand on (u, v, s) of each section
        [N m, N m, N]; ``cable_forces`` (3N) cable tensions [N] (negative values are treated as
        zero: cables only pull). ``cable_lengths`` (3N) [m] quantized to the encoder resolution
        (39.9 um; ``quantize_encoder=False``: exact); ``configuration`` (3N) (u, v, s) per
        section; ``velocity`` (3N) their rates. Mechanical stops keep s in [rest_length,
        max_length] and each section's bend below max_bend. All outputs are discrete state (no
        feedthrough). Scalar types float and AutoDiffXd (a quantized reading has zero
        derivative).
        """

        def _construct(
            self,
            params=HAPTOCT,
            dynamics=DeviceDynamics(),
            rate=HAPTIC_RATE,
            initial=None,
            quantize_encoder=True,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(params, HaptOctParams):
                raise ValueError("params must be a HaptOctParams")
            require_positive("rate", rate)
            self.params = params
            self.dynamics = dynamics
            self.rate = rate
            self.quantize_encoder = bool(quantize_encoder)
            if T == Expression and self.quantize_encoder:
                raise ValueError(
                    "HaptOctDevice: the quantized encoder has no symbolic form; build the device "
                    "with quantize_encoder=False to convert it with ToSymbolic()"
                )
            self.h = h = 1.0 / rate
            N = params.num_sections
            self.N = N
            self.J = tendon_jacobian(params.cable_offset)
            self.cable_jacobian = block_tendon_jacobian([params.cable_offset] * N)
            """(3N x 3N) cable lengths = cable_jacobian @ q (eq. 2.6-2.8 per section)."""
            mass = np.tile([dynamics.bend_inertia, dynamics.bend_inertia, dynamics.axial_mass], N)
            damping = np.tile(
                [dynamics.bend_damping, dynamics.bend_damping, dynamics.axial_damping], N
            )
            # Semi-implicit Euler: qd+ = (qd + h f / m) / (1 + h b / m), q+ = q + h qd+.
            self._keep = 1.0 / (1.0 + h * damping / mass)
            self._gain = (h / mass) * self._keep
            q0 = (
                np.tile([0.0, 0.0, params.rest_length], N)
                if initial is None
                else np.asarray(initial, dtype=float)
            )
            if q0.shape != (3 * N,):
                raise ValueError(f"initial must have shape ({3 * N},)")
            self.initial = q0
            self._operator = self.DeclareVectorInputPort("operator_force", 3 * N)
            self._cables = self.DeclareVectorInputPort("cable_forces", 3 * N)
            self.configuration_state = self.DeclareDiscreteState(BasicVector_[T](q0))
            self.velocity_state = self.DeclareDiscreteState(BasicVector_[T](np.zeros(3 * N)))
            self.encoder_state = self.DeclareDiscreteState(
                BasicVector_[T](self.quantize(self.cable_lengths(q0)))
            )
            self.DeclarePeriodicDiscreteUpdateEvent(h, 0.0, self._update)
            self.DeclareStateOutputPort("cable_lengths", self.encoder_state)
            self.DeclareStateOutputPort("configuration", self.configuration_state)
            self.DeclareStateOutputPort("velocity", self.velocity_state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.params,
                other.dynamics,
                other.rate,
                other.initial,
                other.quantize_encoder,
                converter=converter,
            )

        def set_configuration(
            self, context: Context, q: Sequence[float], qd: Optional[Sequence[float]] = None
        ) -> None:
            """Put the device at configuration q (3N) with rates qd (default 0) in a context,
            its encoder reading included."""
            q = np.asarray(q, dtype=float)
            if q.shape != (3 * self.N,) or not np.all(np.isfinite(q)):
                raise ValueError(f"q must be a finite vector of size {3 * self.N}")
            self.set_state(
                context, q, np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float)
            )

        def set_state(self, context: Context, q: np.ndarray, qd: np.ndarray) -> None:
            """Set configuration q and rates qd (3N each, of this system's scalar type, e.g.
            AutoDiffXd) and the encoder reading they give, unchecked."""
            context.SetDiscreteState(self.configuration_state, q)
            context.SetDiscreteState(self.velocity_state, qd)
            context.SetDiscreteState(self.encoder_state, self.quantize(self.cable_lengths(q)))

        def step_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
            """(keep, gain), each (3N,): the per-coordinate coefficients of the semi-implicit
            Euler step before the stops, qd+ = keep * qd + gain * (f_operator - J^T f_cables)
            and q+ = q + h qd+ (J = ``cable_jacobian``); keep = 1 / (1 + h b / m),
            gain = h keep / m. Copies: changing them does not change the device."""
            return self._keep.copy(), self._gain.copy()

        def cable_lengths(self, q: np.ndarray) -> np.ndarray:
            """Exact cable lengths (3N) [m] for configuration q (3N) by eq. 2.6-2.8."""
            return self.cable_jacobian @ np.asarray(q)

        def quantize(self, lengths: np.ndarray) -> np.ndarray:
            """Encoder reading: lengths rounded to whole counts of the encoder resolution
            (unchanged with ``quantize_encoder=False``)."""
            if not self.quantize_encoder:
                return lengths
            res = self.params.encoder_resolution
            return np.round(values(lengths) / res) * res

        def _update(self, context, discrete_state):
            q = context.get_discrete_state(self.configuration_state).CopyToVector()
            qd = context.get_discrete_state(self.velocity_state).CopyToVector()
            f_op = self._operator.Eval(context)
            f_cable = floor_at(self._cables.Eval(context), 0.0)
            net = f_op - f_cable @ self.cable_jacobian
            if not all_finite(net):  # one check at 2.5 kHz; name the culprit only when it fails
                for name, value in (("operator_force", f_op), ("cable_forces", f_cable)):
                    if not all_finite(value):
                        raise system_error(
                            self, f"input port '{name}' is not finite", context, str(values(value))
                        )
            qd_new = self._keep * qd + self._gain * net
            q_new = q + self.h * qd_new
            self._stops(q_new, qd_new)
            discrete_state.get_mutable_vector(self.configuration_state).SetFromVector(q_new)
            discrete_state.get_mutable_vector(self.velocity_state).SetFromVector(qd_new)
            discrete_state.get_mutable_vector(self.encoder_state).SetFromVector(
                self.quantize(self.cable_jacobian @ q_new)
            )

        def _stops(self, q, qd):
            """Mechanical stops, in place: s in [rest_length, max_length], bend <= max_bend."""
            p = self.params
            if T == Expression:
                return self._symbolic_stops(q, qd)
            for i in range(self.N):
                s = q[3 * i + 2]
                if s < p.rest_length or s > p.max_length:
                    q[3 * i + 2] = min(max(s, p.rest_length), p.max_length)
                    qd[3 * i + 2] = 0.0
                theta_squared = q[3 * i] ** 2 + q[3 * i + 1] ** 2
                if theta_squared > p.max_bend**2:  # (the square root's derivative is singular at 0)
                    q[3 * i : 3 * i + 2] *= p.max_bend / np.sqrt(theta_squared)
                    qd[3 * i : 3 * i + 2] = 0.0

        def _symbolic_stops(self, q, qd):
            """``_stops`` as symbolic if-then-else expressions."""
            p = self.params
            zero = Expression(0.0)
            for i in range(self.N):
                s = as_expression(q[3 * i + 2])
                outside = symbolic.logical_or(s < p.rest_length, s > p.max_length)
                q[3 * i + 2] = symbolic.min(symbolic.max(s, p.rest_length), p.max_length)
                qd[3 * i + 2] = symbolic.if_then_else(outside, zero, as_expression(qd[3 * i + 2]))
                theta_squared = as_expression(q[3 * i] ** 2 + q[3 * i + 1] ** 2)
                beyond = theta_squared > p.max_bend**2
                scale = symbolic.if_then_else(
                    beyond, p.max_bend / symbolic.sqrt(theta_squared), Expression(1.0)
                )
                for k in (3 * i, 3 * i + 1):
                    q[k] = q[k] * scale
                    qd[k] = symbolic.if_then_else(beyond, zero, as_expression(qd[k]))

    return Impl


HaptOctDevice = HaptOctDevice_[None]


@dataclass
class OperatorParams:
    """A human hand as a spring-damper on each section's (u, v, s) (chosen values).

    Fingers on a 10 cm section: about 300 N/m along it and, at the section's tip, about
    300 N/m x (0.1 m)^2 = 3 N m/rad in bending; damping about 10 N s/m (arm and hand
    impedance in the literature spans 100-1000 N/m and 5-30 N s/m).
    """

    bend_stiffness: float = 3.0
    """[N m/rad]"""
    bend_damping: float = 0.1
    """[N m s/rad]"""
    axial_stiffness: float = 300.0
    """[N/m]"""
    axial_damping: float = 10.0
    """[N s/m]"""

    def __post_init__(self):
        require_fields(self)
        for name in ("bend_stiffness", "axial_stiffness"):
            require_positive(name, getattr(self, name))
        for name in ("bend_damping", "axial_damping"):
            require_nonnegative(name, getattr(self, name))


@TemplateSystem.define("Operator_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def Operator_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The operator's hand pulling the device towards an intended configuration trajectory.

        .. pydrake_system::

            name: Operator
            input_ports:
            - device_configuration
            - device_velocity
            output_ports:
            - force

        ``intent(t)`` returns the intended (u, v, s) per section (3N) and its rate (called with
        the float time, for every scalar type). ``force`` (3N) = K (q_intent - q) +
        B (qd_intent - qd) is what the hand applies to the device and, reversed, what it feels
        (the interaction force; log this port).
        """

        def _construct(self, intent, num_sections=3, params=OperatorParams(), converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not callable(intent):
                raise ValueError("intent must be a callable t -> (q_intent, qd_intent)")
            self.intent = intent
            self.num_sections = num_sections
            self.params = params
            n = 3 * num_sections
            self.n = n
            self._k = np.tile(
                [params.bend_stiffness, params.bend_stiffness, params.axial_stiffness], num_sections
            )
            self._b = np.tile(
                [params.bend_damping, params.bend_damping, params.axial_damping], num_sections
            )
            self._q = self.DeclareVectorInputPort("device_configuration", n)
            self._qd = self.DeclareVectorInputPort("device_velocity", n)
            self.DeclareVectorOutputPort("force", n, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other.intent, other.num_sections, other.params, converter=converter
            )

        def _calc(self, context, output):
            q_d, qd_d = self.intent(numeric_value(context.get_time()))
            q, qd = self._q.Eval(context), self._qd.Eval(context)
            force = self._k * (q_d - q) + self._b * (qd_d - qd)
            if not all_finite(force):  # one check at 2.5 kHz; name the culprit only when it fails
                for name, value in (("device_configuration", q), ("device_velocity", qd)):
                    if not all_finite(value):
                        raise system_error(
                            self, f"input port '{name}' is not finite", context, str(values(value))
                        )
                raise system_error(self, "intent is not finite", context, str(values(q_d)))
            output.SetFromVector(force)

    return Impl


Operator = Operator_[None]


@dataclass
class Bound:
    """A virtual obstacle in configuration space (eq. 2.10 generalised).

    Forbids ``axis`` ("u" or "v") of ``section`` beyond ``limit`` [rad] on the side ``side``
    (+1: values above the limit are forbidden, -1: values below). ``gain`` [N/rad] per unit
    of penetration.
    """

    section: int = 2
    axis: str = "u"
    limit: float = 0.0
    side: int = 1
    gain: float = 20.0

    def __post_init__(self):
        require_fields(self)
        if self.axis not in ("u", "v"):
            raise ValueError(f"axis must be 'u' or 'v', got {self.axis!r}")
        if self.side not in (1, -1):
            raise ValueError(f"side must be +1 or -1, got {self.side!r}")
        require_int("section", self.section, 0)
        require_positive("gain", self.gain)
        if not math.isfinite(self.limit):
            raise ValueError(f"limit must be finite, got {self.limit}")


@dataclass
class ImpedanceParams:
    """Gains of the impedance display, eq. 2.4-2.5 and 2.10 (per cable)."""

    C_e: float = 450.0
    """Force per unit slave error [N/m] (of master cable length). The default is just below
    the largest gain for which the direct loop is stable at 0.1 s one-way delay (467 N/m,
    ``diagrams/delay_stability.py``); at 1500 N/m it is unstable even without delay (the 26 Hz
    link's sample-and-hold)."""
    C_de: float = 10.0
    """Force per unit error rate [N s/m]."""
    pretension: float = 0.0
    """Constant tension added to every cable [N] (keeps cables taut, so that the display is
    linear about rest: the operating point of ``continuum_drake.analysis``)."""
    error_deadband: float = 0.0
    """Errors smaller than this [m] are not displayed; larger ones are reduced by it (the
    slave's tracking noise is then not felt as an obstacle)."""
    C_max: float = 300.0
    """Force per unit over-extension beyond l_max [N/m]."""
    l_max: list[float] = field(default_factory=lambda: [0.20, 0.20, 0.20])
    """Maximum cable length per section [m] (default: the device's 100% extension)."""
    force_limit: float = 8.0
    """Largest cable tension the motors produce [N]."""
    force_rate_limit: float = 600.0
    """Largest change of a cable force [N/s] (default 0.6 N/ms, 7.5% of the default
    force_limit: any 1 ms window holds at most three 2.5 kHz updates, so a force never
    changes by more than 10% of force_limit per ms), so that a packet arriving after an
    outage is not felt as a jolt."""
    bounds: list[Bound] = field(default_factory=list)
    """Virtual obstacles (``Bound``)."""

    def __post_init__(self):
        require_fields(self)
        for name in ("C_e", "C_de", "C_max", "error_deadband", "pretension"):
            require_nonnegative(name, getattr(self, name))
        require_positive("force_limit", self.force_limit)
        require_rate("force_rate_limit", self.force_rate_limit)
        for k, length in enumerate(self.l_max):
            require(f"l_max[{k}]", length, lambda x: x > 0, "a positive length [m]")
        if not all(isinstance(b, Bound) for b in self.bounds):
            raise ValueError("bounds must be Bound instances")


@TemplateSystem.define("HaptOctImpedance_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def HaptOctImpedance_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """The impedance display of 2.2.6-2.2.7 at the on-board rate.

        .. pydrake_system::

            name: HaptOctImpedance
            input_ports:
            - cable_lengths
            - slave_error
            output_ports:
            - cable_forces

        Every 1/rate s, per cable: F = C_e e + C_de de + C_max (l - l_max) H(l - l_max) + the
        bound terms, limited to [0, force_limit] [N] (e first reduced by ``error_deadband``);
        each force then moves towards that value by at most force_rate_limit / rate per update.
        ``slave_error`` (3N) [m] is the per-cable error L(q_master) - L(q_slave) in master cable
        units, held between packets; ``de`` is estimated per packet: when a new value arrives,
        the difference from the previous packet over the time between their arrivals, held
        until the next one (a derivative of the held signal would be zero between packets and
        impulsive at each). A bound on section i's u or v with penetration p > 0 adds
        gain p max(0, dl_k/dp) / d on each cable k of that section: the cables whose length
        grows with the penetration pull, in proportion, and none pushes.
        """

        def _construct(
            self, params=ImpedanceParams(), device=HAPTOCT, rate=HAPTIC_RATE, converter=None
        ):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(params, ImpedanceParams):
                raise ValueError("params must be an ImpedanceParams")
            require_positive("rate", rate)
            N = device.num_sections
            if len(params.l_max) != N:
                raise ValueError(f"l_max needs one length per section ({N})")
            for b in params.bounds:
                if b.section >= N:
                    raise ValueError(
                        f"bound section {b.section} out of range (device has {N} sections)"
                    )
            self.params = params
            self.device = device
            self.rate = rate
            self.N = N
            self.d = device.cable_offset
            self._l_max = np.repeat(params.l_max, 3)
            J = tendon_jacobian(self.d)
            self._config_of_lengths = np.linalg.inv(J)  # (u, v, s) = J^-1 l per section (Table 2.1)
            self._bounds = [
                (
                    b,
                    3 * b.section,
                    0 if b.axis == "u" else 1,
                    np.maximum(J[:, 0 if b.axis == "u" else 1] * b.side / self.d, 0.0),
                )
                for b in params.bounds
            ]
            n = 3 * N
            self.n = n
            self._lengths = self.DeclareVectorInputPort("cable_lengths", n)
            self._error = self.DeclareVectorInputPort("slave_error", n)
            self.forces_state = self.DeclareDiscreteState(BasicVector_[T](np.zeros(n)))
            """Discrete-state group of the cable forces [N] (3N), the ``cable_forces`` output."""
            self.memory_state = self.DeclareDiscreteState(
                BasicVector_[T](np.concatenate([np.zeros(2 * n), [-1.0]]))
            )
            """Discrete-state group of the packet memory (6N + 1): [last packet value (3N), de
            estimate (3N), time of the last packet (-1: none yet)]."""
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
            self.DeclareStateOutputPort("cable_forces", self.forces_state)
            self._max_step = params.force_rate_limit / rate

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other.device, other.rate, converter=converter)

        def forces(
            self, lengths: np.ndarray, error: np.ndarray, error_rate: np.ndarray
        ) -> np.ndarray:
            """Cable forces [N] (3N) for given lengths, error and error rate."""
            p = self.params
            over = lengths - self._l_max
            if p.error_deadband > 0:
                error = np.maximum(error - p.error_deadband, 0.0) + np.minimum(
                    error + p.error_deadband, 0.0
                )
            F = p.pretension + p.C_e * error + p.C_de * error_rate + p.C_max * np.maximum(over, 0.0)
            for bound, k, axis, pulls in self._bounds:
                value = self._config_of_lengths[axis] @ lengths[k : k + 3]
                penetration = bound.side * (value - bound.limit)
                if penetration > 0:
                    F[k : k + 3] += bound.gain * penetration * pulls
            return np.clip(F, 0.0, p.force_limit)

        def step(
            self,
            forces: np.ndarray,
            memory: np.ndarray,
            lengths: np.ndarray,
            error: np.ndarray,
            t: float,
        ) -> tuple[np.ndarray, Optional[np.ndarray]]:
            """One update at time ``t`` [s]: (new forces (3N), new packet memory (6N + 1), or
            None when no new packet arrived) from the present forces, packet memory, cable
            lengths and slave error (what ``_update`` does; the HaptOct emulator's firmware runs
            it)."""
            n = self.n
            rate, new_memory = memory[n : 2 * n], None
            if differs(error, memory[:n]):  # a new packet: estimate de over the inter-arrival time
                t_last = memory[2 * n]
                if t_last >= 0:
                    rate = (error - memory[:n]) / max(t - t_last, 1e-9)
                new_memory = np.concatenate([error, rate, [t]])
            step = self._max_step
            target = self.forces(lengths, error, rate)
            return forces + np.clip(target - forces, -step, step), new_memory

        def _update(self, context, discrete_state):
            memory = context.get_discrete_state(self.memory_state).CopyToVector()
            lengths = self._lengths.Eval(context)
            error = self._error.Eval(context)
            for name, value in (("slave_error", error), ("cable_lengths", lengths)):
                if not all_finite(value):
                    raise ValueError(f"HaptOctImpedance input port '{name}' is not finite")
            previous = context.get_discrete_state(self.forces_state).CopyToVector()
            forces, new_memory = self.step(previous, memory, lengths, error, context.get_time())
            if new_memory is not None:
                discrete_state.get_mutable_vector(self.memory_state).SetFromVector(new_memory)
            discrete_state.get_mutable_vector(self.forces_state).SetFromVector(forces)

    return Impl


HaptOctImpedance = HaptOctImpedance_[None]


@dataclass(frozen=True)
class KinematicScaling:
    """Master (u, v, s) -> slave (U, V, s) per section (2.2.7).

    Bends map one to one; the master's arc length from ``rest_length`` to ``master_max``
    maps linearly onto the slave section's [s_min, s_max]. An inextensible slave section has
    s_min = s_max (its length): the master's extension then maps to nothing (gain 0).
    """

    rest_length: float
    master_max: tuple
    slave_range: tuple

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(G, g0): slave q = G master q + g0 (3N), G block diagonal."""
        N = len(self.slave_range)
        G = np.zeros((3 * N, 3 * N))
        g0 = np.zeros(3 * N)
        for i, ((s_min, s_max), m_max) in enumerate(zip(self.slave_range, self.master_max)):
            scale = (s_max - s_min) / (m_max - self.rest_length)
            G[3 * i, 3 * i] = G[3 * i + 1, 3 * i + 1] = 1.0
            G[3 * i + 2, 3 * i + 2] = scale
            g0[3 * i + 2] = s_min - scale * self.rest_length
        return G, g0


INEXTENSIBLE_MASTER_RANGE = 1.3
"""Master extension range (as a multiple of its rest length) given to an inextensible slave
section, whose length it does not change."""


def default_scaling(
    slave_sections: Sequence[SectionParams],
    device: HaptOctParams = HAPTOCT,
    master_max: Optional[Sequence[float]] = None,
) -> KinematicScaling:
    """Scaling with the master's extension range matched to the slave's (e.g. 30%: 13 cm); an
    inextensible slave section (no s_min, s_max: the Tendril) keeps its length whatever the
    master's extension."""
    ranges = tuple(
        (s.s_min, s.s_max) if s.extensible else (s.length, s.length) for s in slave_sections
    )
    if master_max is None:
        master_max = tuple(
            device.rest_length * (s.s_max / s.s_min if s.extensible else INEXTENSIBLE_MASTER_RANGE)
            for s in slave_sections
        )
    return KinematicScaling(device.rest_length, tuple(master_max), ranges)


@TemplateSystem.define("MasterKinematics_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def MasterKinematics_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Cable lengths -> the slave's commanded configuration (2.2.7).

        .. pydrake_system::

            name: MasterKinematics
            input_ports:
            - cable_lengths
            output_ports:
            - command

        (u, v, s) per section by Table 2.1 (``allen_from_tendons``), then ``KinematicScaling``.
        """

        def _construct(self, scaling, device=HAPTOCT, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.scaling = scaling
            self.device = device
            self.G, self.g0 = scaling.matrices()
            n = 3 * device.num_sections
            if self.G.shape != (n, n):
                raise ValueError("scaling must cover every device section")
            self._lengths = self.DeclareVectorInputPort("cable_lengths", n)
            self.DeclareVectorOutputPort("command", n, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.scaling, other.device, converter=converter)

        def master_configuration(self, lengths: np.ndarray) -> np.ndarray:
            """The master's (u, v, s) per section (3N) of cable lengths (3N) [m] (Table 2.1)."""
            d = self.device.cable_offset
            return np.concatenate(
                [
                    allen_from_tendons(lengths[3 * i : 3 * i + 3], d)
                    for i in range(self.device.num_sections)
                ]
            )

        def _calc(self, context, output):
            lengths = np.asarray(self._lengths.Eval(context))
            if not all_finite(lengths):
                raise system_error(
                    self, "input port 'cable_lengths' is not finite", context, str(values(lengths))
                )
            try:
                configuration = self.master_configuration(lengths)
            except ValueError as error:  # lengths no constant-curvature section can have
                raise system_error(
                    self, "input port 'cable_lengths' is impossible", context, str(error)
                ) from error
            if not all_finite(configuration):
                raise system_error(
                    self, "input port 'cable_lengths' is impossible", context, str(values(lengths))
                )
            output.SetFromVector(self.G @ configuration + self.g0)

    return Impl


MasterKinematics = MasterKinematics_[None]


def error_to_master_matrix(
    scaling: KinematicScaling,
    slave_sections: Sequence[SectionParams],
    device: HaptOctParams = HAPTOCT,
) -> np.ndarray:
    """(3N, 3N) E with e_master = E e_slave: slave per-cable errors (slave muscle units, eq.
    2.6-2.8 with the slave's d) -> the same configuration error in master cable units. An
    inextensible slave section (scaling gain 0 on s) passes no error in s (pseudo-inverse)."""
    G, _ = scaling.matrices()
    N = device.num_sections
    E = np.zeros((3 * N, 3 * N))
    Jm = tendon_jacobian(device.cable_offset)
    for i, sec in enumerate(slave_sections):
        block = slice(3 * i, 3 * i + 3)
        E[block, block] = (
            Jm @ np.linalg.pinv(G[block, block]) @ np.linalg.inv(tendon_jacobian(sec.d))
        )
    return E


__all__ = [
    "HAPTIC_RATE",
    "DeviceDynamics",
    "HaptOctDevice",
    "HaptOctDevice_",
    "OperatorParams",
    "Operator",
    "Operator_",
    "Bound",
    "ImpedanceParams",
    "HaptOctImpedance",
    "HaptOctImpedance_",
    "KinematicScaling",
    "default_scaling",
    "MasterKinematics",
    "MasterKinematics_",
    "error_to_master_matrix",
]
