"""``TendonController``: section bends to tendon commands, from the routing model's statics and
the tendons' own sensors (docs/tendons.md)."""

import sys
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem
from scipy.optimize import nnls

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, values
from continuum_drake.errors import system_error
from continuum_drake.kinematics import MAX_BEND
from continuum_drake.pcc.model import PccModel
from continuum_drake.tendons.actuation import COMMAND_PORTS
from continuum_drake.tendons.routing import CONTROL_MODES, TendonGeometry, TendonRouting
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_nonnegative,
    require_positive,
)


@dataclass
class TendonControllerParams:
    """Gains and limits of ``TendonController`` (chosen for the Tendril)."""

    rate: float = 250.0
    """Update rate [Hz]."""
    pretension: float = 0.5
    """Least tension every tendon keeps [N], so that none goes slack."""
    max_tension: float = 40.0
    """Largest tension commanded [N]."""
    kp: float = 3.0
    """Feedback stiffness on each section's bend error, as a multiple of the section's own
    bending stiffness [-] (beside the statics' feed-forward)."""
    kd: float = 3.0
    """Feedback damping on each section's bend rate, as seconds of its bending stiffness [s]:
    the damping the lightly damped backbone lacks."""
    max_motor_speed: float = 0.05
    """Fastest a motor takes up or lets out its tendon under displacement control [m/s]."""
    rate_filter: float = 0.05
    """Time constant of the first-order low-pass on the measured bend rate [s] (the sampled
    difference would feed the light distal joints' fast modes back)."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_positive("controller.rate", self.rate)
        require_nonnegative("controller.pretension", self.pretension)
        require_positive("controller.max_tension", self.max_tension)
        if self.max_tension <= self.pretension:
            raise ValueError(
                f"controller.max_tension must exceed controller.pretension, got "
                f"{self.max_tension} <= {self.pretension}"
            )
        require_nonnegative("controller.kp", self.kp)
        require_nonnegative("controller.kd", self.kd)
        require_positive("controller.rate_filter", self.rate_filter)
        require_positive("controller.max_motor_speed", self.max_motor_speed)


def sensed_path_lengths(
    geometry: TendonGeometry, tensions: np.ndarray, motor_positions: np.ndarray
) -> np.ndarray:
    """Each tendon's path length [m] from its sensors: L = L_rest - x + t / k, the motor
    position x [m] (encoder), the motor-side tension t [N] (load cell), k the routing's
    stiffness [N/m]."""
    return geometry.rest_lengths - motor_positions + tensions / geometry.routing.stiffness


def holding_tensions(
    geometry: TendonGeometry,
    q: np.ndarray,
    pretension: float = 0.0,
    statics: Optional[np.ndarray] = None,
) -> tuple[np.ndarray, float]:
    """Tensions t >= ``pretension`` [N] whose generalized force -J(q)^T t best holds the robot at
    q against its springs and gravity (``statics``, E(q) + G(q) [N m, N], computed when not
    given; least squares over the joints, ``scipy.optimize.nnls``), and the residual's norm
    [N m]."""
    model = geometry.model
    J = geometry.jacobian(q)
    hold = model.elastic_forces(q) + model.gravity_forces(q) if statics is None else statics
    base = np.full(geometry.num_tendons, float(pretension))
    extra, residual = nnls(-J.T, hold + J.T @ base)
    return base + extra, float(residual)


@TemplateSystem.define("TendonController_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def TendonController_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Section bends to the commands of a tendon-driven robot's motors.

        .. pydrake_system::

            name: TendonController
            input_ports:
            - command
            - tensions
            - motor_positions
            output_ports:
            - tensions (or motor_positions)
            - estimated_bends

        Every 1/rate s, from the commanded bends (2N: U_i, V_i per section [rad]): the
        joint coordinates q_c of those bends spread evenly (``PccModel.constant_curvature``),
        their path lengths L_c and the holding tensions t_c (``holding_tensions``: the routing
        model's statics, >= ``pretension``). The tendons' sensors, the motor-side ``tensions`` t [N]
        (load cells) and ``motor_positions`` x [m] (encoders), give each tendon's path length
        L = L_rest - x + t / k (``routing.stiffness``), hence the bend error
        e = pinv(J S^+) (L - L_c) (J the routing Jacobian at q_c, S^+ the even spread) and its
        rate (a sampled difference, low-passed with time constant ``rate_filter``). The
        feedback section moments M = -K_s (kp e + kd de/dt) (K_s each section's
        bending stiffness, k_u / 2 and k_v / 2 of its ``SectionParams``) become tensions by least
        squares on -J^T dt = S^T M; each section's tendons are raised together until the least
        is ``pretension``, and all are held within [pretension, max_tension]. Tension control
        commands those tensions. Displacement control needs no feedback (the tendons' stiffness
        holds the shape): it moves each motor towards the position that gives t_c at L_c,
        x = L_rest - L_c + t_c / k, at most ``max_motor_speed``. Output ``estimated_bends``
        (2N) [rad] is b_c + e, the bends the sensors give. The outputs are held between
        updates. A non-finite input, or a commanded section bend hypot(U, V) beyond
        ``kinematics.MAX_BEND``, raises ``SimulationError`` naming the port. The command's
        derivatives are dropped (its values set the operating point), so an AutoDiffXd
        controller is differentiable in its measurements only. Needs an inextensible model and
        at least 3 tendons per section (``ValueError`` otherwise)."""

        def _construct(
            self,
            model: PccModel,
            routing: TendonRouting = TendonRouting(),
            control: str = "tension",
            params: TendonControllerParams = TendonControllerParams(),
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            require_choice("control", control, CONTROL_MODES)
            if model.extensible:
                raise ValueError(
                    "TendonController needs an inextensible model (its statics hold the rest "
                    "lengths; tendons would compress an extensible section)"
                )
            if routing.tendons_per_section < 3:
                raise ValueError(
                    "routing.tendons_per_section must be >= 3 for TendonController: fewer tendons "
                    "cannot hold a bend in every direction"
                )
            self.model, self.control, self.params = model, control, params
            self.geometry = TendonGeometry(model, routing)
            self.routing = self.geometry.routing  # the geometry's own copy
            N, nt = model.num_sections, self.geometry.num_tendons
            self._command = self.DeclareVectorInputPort("command", 2 * N)
            self._tensions = self.DeclareVectorInputPort("tensions", nt)
            self._positions = self.DeclareVectorInputPort("motor_positions", nt)
            self._feedforward_key = None
            self._bend_map = model.bend_map  # (2N, nq): the model is inextensible
            self._spread = np.linalg.pinv(self._bend_map)
            self._section_stiffness = np.array(
                [k / 2 for s in model.sections for k in (s.k_u, s.k_v)]
            )
            rest = np.full(nt, params.pretension)
            initial = rest if control == "tension" else rest / routing.stiffness
            # the held output, then the last measured path lengths (for their rate)
            self.output_state = self.DeclareDiscreteState(BasicVector_[T](initial))
            self.length_state = self.DeclareDiscreteState(
                BasicVector_[T](self.geometry.rest_lengths.copy())
            )
            self.started_state = self.DeclareDiscreteState(1)
            """1 once the first measurement has been taken."""
            self.rate_state = self.DeclareDiscreteState(2 * N)
            """The low-passed bend rate [rad/s] (2N)."""
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / params.rate, 0.0, self._update)
            self.DeclareStateOutputPort(COMMAND_PORTS[control], self.output_state)
            self.estimate_state = self.DeclareDiscreteState(2 * N)
            """The section bends the tendons' sensors give, b_c + e [rad] (2N)."""
            self.DeclareStateOutputPort("estimated_bends", self.estimate_state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other.model, other.routing, other.control, other.params, converter=converter
            )

        def feedforward(self, bends: np.ndarray) -> tuple[np.ndarray, ...]:
            """(L_c, t_c, E, A) of the bends (2N): the path lengths [m] and holding tensions [N]
            there, the map E from path-length error to bend error [rad/m] and the map A from
            section moments to tensions [N/(N m)]."""
            key = np.asarray(bends, dtype=float).tobytes()
            if self._feedforward_key != key:
                q = self.model.constant_curvature(bends)
                tensions, _ = holding_tensions(self.geometry, q, self.params.pretension)
                J = self.geometry.jacobian(q)
                E = np.linalg.pinv(J @ self._spread)
                A = np.linalg.pinv(-J.T) @ self._bend_map.T
                self._feedforward = (self.geometry.lengths(q), tensions, E, A)
                self._feedforward_key = key
            return self._feedforward

        def _update(self, context, discrete_state):
            ports = (self._command, self._tensions, self._positions)
            command, tensions, positions = (port.Eval(context) for port in ports)
            for port, value in zip(ports, (command, tensions, positions)):
                if not all_finite(value):
                    raise system_error(self, f"input '{port.get_name()}' is not finite", context)
            if np.hypot(*values(command).reshape(-1, 2).T).max() > MAX_BEND:
                raise system_error(
                    self,
                    f"input 'command' has a section bend hypot(U, V) beyond {MAX_BEND:g} rad",
                    context,
                    str(values(command)),
                )
            p, k = self.params, self.routing.stiffness
            target, hold, E, A = self.feedforward(values(command))
            lengths = sensed_path_lengths(self.geometry, tensions, positions)
            previous = context.get_discrete_state(self.length_state).CopyToVector()
            if not context.get_discrete_state(self.started_state).GetAtIndex(0):
                previous = lengths  # the first sample: no rate yet
                discrete_state.get_mutable_vector(self.started_state).SetAtIndex(0, 1.0)
            error = E @ (lengths - target)
            filtered = context.get_discrete_state(self.rate_state).CopyToVector()
            blend = 1.0 / (1.0 + p.rate * p.rate_filter)
            rate = filtered + blend * (E @ (lengths - previous) * p.rate - filtered)
            if self.control == "tension":
                tension = hold - A @ (self._section_stiffness * (p.kp * error + p.kd * rate))
            else:  # the tendons' stiffness holds the shape: the statics' tensions only
                tension = hold.copy()
            sections = self.geometry.tendon_section
            for i in range(self.model.num_sections):
                mine = sections == i
                low = min(tension[mine])
                if low < p.pretension:
                    tension[mine] = tension[mine] + (p.pretension - low)
            tension = np.clip(tension, p.pretension, p.max_tension)
            if self.control == "tension":
                out = tension
            else:  # towards the position of those tensions at L_c, at most max_motor_speed
                last = context.get_discrete_state(self.output_state).CopyToVector()
                step = p.max_motor_speed / p.rate
                out = last + np.clip(
                    self.geometry.rest_lengths - target + tension / k - last, -step, step
                )
            discrete_state.get_mutable_vector(self.output_state).SetFromVector(out)
            discrete_state.get_mutable_vector(self.length_state).SetFromVector(lengths)
            discrete_state.get_mutable_vector(self.rate_state).SetFromVector(rate)
            discrete_state.get_mutable_vector(self.estimate_state).SetFromVector(
                values(command) + error
            )

    return Impl


TendonController = TendonController_[None]

__all__ = [
    "TendonController",
    "TendonController_",
    "TendonControllerParams",
    "holding_tensions",
    "sensed_path_lengths",
]
