"""The OctArm slave (2.2.8-2.2.9): McKibben muscle actuation, configuration controller,
and a compliant planar surface.

Muscles. Each section has three extending McKibben muscles at 0, 120 and 240 degrees and
radius d (eq. 2.6-2.8). Muscle i of a section pushes with F_i = c_p (p_i - p_rest) [N]
relative to the rest pressure p_rest at which the section sits at its spring rest length
(the mid-range length of Table 3.1, Ch. 3.4), so that pressures in [0, p_max] span the
section's extension range. The section's generalized forces are J(d)^T F (J the tendon
Jacobian d(l1, l2, l3)/d(U, V, s)); the PCC model applies the section torque on every u
(or v) joint of the section, since U = sum of u_j.
"""

import math
import sys
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.primitives import AffineSystem, Saturation
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, numeric_value, values
from continuum_drake.control_settings import LAWS, AdaptiveParams, MpcParams
from continuum_drake.errors import system_error
from continuum_drake.kinematics import block_tendon_jacobian
from continuum_drake.params import P_MAX
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.multibody_chain import plant_scratch
from continuum_drake.validation import (
    require,
    require_choice,
    require_fields,
    require_nonnegative,
    require_positive,
    require_rate,
    require_time,
)


@dataclass
class MuscleParams:
    """McKibben muscles of a multi-section arm."""

    p_max: float = P_MAX
    """Largest pressure [Pa]; pressures are limited to [0, p_max]."""
    max_force: list[float] = field(default_factory=lambda: [60.0, 40.0, 25.0])
    """Force of one muscle at p_max (relative to p_rest) per section, base to tip [N]; chosen
    with ``OCTARM``'s axial stiffness so that all three muscles from 0 to p_max span the
    section's extension range: k_s (s_max - s_min) / 2 = 3 max_force."""

    def __post_init__(self):
        require_fields(self)
        if not (math.isfinite(self.p_max) and self.p_max > 0):
            raise ValueError(f"p_max must be > 0 Pa, got {self.p_max}")
        if not all(math.isfinite(f) and f > 0 for f in self.max_force):
            raise ValueError(f"max_force must be positive forces [N], got {self.max_force}")

    @property
    def p_rest(self) -> float:
        """Pressure at which a muscle exerts no net force [Pa]: p_max / 2."""
        return self.p_max / 2.0

    def force_per_pressure(self, section: int) -> float:
        """c_p [N/Pa] of a section's muscles: max_force / (p_max - p_rest)."""
        return self.max_force[section] / (self.p_max - self.p_rest)


def section_force_map(model: PccModel) -> np.ndarray:
    """(nq, 3N) matrix S with tau = S [tau_U, tau_V, tau_s] per section.

    Each section's (U, V) torque goes on every u (v) joint of the section, its axial force on
    its arc length.
    """
    S = np.zeros((model.nq, 3 * model.num_sections))
    n = model.segments_per_section
    for i in range(model.num_sections):
        for j in range(i * n, (i + 1) * n):
            S[model.u_index[j], 3 * i] = 1.0
            S[model.v_index[j], 3 * i + 1] = 1.0
        if model.extensible:
            S[model.s_index[i], 3 * i + 2] = 1.0
    return S


def muscle_to_generalized(model: PccModel, muscles: MuscleParams = MuscleParams()) -> np.ndarray:
    """(nq, 3N) matrix A with tau = A F, F the 3N muscle forces [N] (J(d)^T per section)."""
    if len(muscles.max_force) < model.num_sections:
        raise ValueError(f"muscles.max_force needs {model.num_sections} entries")
    return section_force_map(model) @ block_tendon_jacobian([sec.d for sec in model.sections]).T


def muscle_actuation_map(
    model: PccModel, muscles: MuscleParams = MuscleParams()
) -> tuple[np.ndarray, np.ndarray]:
    """(D, y0) with tau = D p + y0 = A C (p - p_rest) [N m or N] for pressures p (3N, Pa),
    C = diag(c_p)."""
    A = muscle_to_generalized(model, muscles)
    c = np.repeat([muscles.force_per_pressure(i) for i in range(model.num_sections)], 3)
    D = A * c
    return D, -D @ np.full(3 * model.num_sections, muscles.p_rest)


def make_muscle_actuation(model: PccModel, muscles: MuscleParams = MuscleParams()) -> AffineSystem:
    """Pressures (3N, Pa) -> generalized forces (nq) as a Drake AffineSystem (C++):
    tau = A C (p - p_rest), C = diag(c_p). Put a ``make_pressure_saturation`` before it."""
    D, y0 = muscle_actuation_map(model, muscles)
    system = AffineSystem(
        np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros(0), np.zeros((model.nq, 0)), D, y0
    )
    system.set_name("muscle_actuation")
    return system


def make_pressure_saturation(model: PccModel, muscles: MuscleParams = MuscleParams()) -> Saturation:
    """Limits every muscle pressure to [0, p_max] (Drake Saturation)."""
    n = 3 * model.num_sections
    system = Saturation(np.zeros(n), np.full(n, muscles.p_max))
    system.set_name("pressure_saturation")
    return system


FEEDFORWARDS = ("none", "reaction_cancelling", "adaptive")
"""``SlaveControllerParams.feedforward``'s choices."""


@dataclass
class SlaveControllerParams:
    """Gains of the slave's configuration controller in section coordinates (U, V, s)."""

    rate: float = 250.0
    """Control (update) rate [Hz]."""
    kp_bend: float = 15.0
    """Proportional gain on bend error [N m/rad], on top of spring feedforward."""
    kd_bend: float = 0.6
    """Damping gain on bend rate [N m s/rad]."""
    kp_axial: float = 2000.0
    """Proportional gain on arc-length error [N/m]."""
    kd_axial: float = 40.0
    """Damping gain on arc-length rate [N s/m]."""
    velocity_filter: float = 0.02
    """Time constant of the first-order filter on finite-difference rates [s]."""
    watchdog_margin: float = 0.5
    """Allowance beyond the command link's delay and jitter [s]: a command older than delay +
    jitter + margin (``LinkParams.watchdog_timeout``) is stale, and the last good one is held and
    flagged. It must exceed the link's packet period (``TeleopConfig`` refuses it otherwise)."""
    reengage_rate: float = 2.0
    """After the watchdog has tripped, the held bend command (U, V) moves towards the fresh
    commands by at most this rate [rad/s] until it has caught up (faster than the operator's
    sweeps, about 0.5 rad/s, so that it does catch up)."""
    reengage_axial_rate: float = 0.1
    """The same for the arc-length command s [m/s]."""
    max_bend_rate: float = 10.0
    """Slew limit, always on: the applied bend command (U, V) follows fresh commands no faster
    than this [rad/s], so no single command steps the arm (a 6.2 rad jump takes 0.62 s). Above
    what the operator's motions need (about 0.5 rad/s; a 26 Hz packet then moves the command by
    0.02 rad, within one 250 Hz update's 0.04 rad)."""
    max_axial_rate: float = 0.5
    """The same for the arc-length command s [m/s]."""
    max_bend: float = 2 * math.pi
    """Largest section bend command |U|, |V| applied [rad]; larger commands are clipped to it
    (as s is to [s_min, s_max]), so no finite command gives a non-finite pressure."""
    rest_timeout: Optional[float] = None
    """Stale for longer than this [s], the held command returns to rest (straight, rest
    lengths) at the re-engagement rates; None: hold the last good command however long the
    commands stay stale (the in-process experiments' behaviour)."""
    feedforward: str = "none"
    """Model feed-forward added to the PD's pressures (``FEEDFORWARDS``): "none", or
    "reaction_cancelling" (``control.ReactionCancelling``: the proximal section's reaction to
    the distal ones' motion), or "adaptive" (``control.AdaptiveFeedforward``: the spring and
    weight of masses and stiffnesses estimated online), from the state the loop's ``sensing``
    gives."""
    law: str = "pd"
    """The pressure law (``LAWS``): "pd" (2.2.8: spring feed-forward and PD, the dissertation's)
    or "mpc" (``control.PredictiveController`` on the model linearised at every update, with
    the PD's pressures as its fallback). The command handling (watchdog, slew, re-engagement)
    is the same for both."""
    mpc: MpcParams = field(default_factory=MpcParams)
    """The predictive controller's settings (with ``law: mpc``)."""
    adaptive: AdaptiveParams = field(default_factory=AdaptiveParams)
    """The adaptive feed-forward's estimator (with ``feedforward: adaptive``)."""
    model_mass_scale: float = 1.0
    """The controller's model (its spring feed-forward and any model feed-forward): its section
    masses over the plant's (1: exact)."""
    model_stiffness_scale: float = 1.0
    """The controller's model: its section stiffnesses (bending and axial) over the plant's."""

    def __post_init__(self):
        require_fields(self)
        if self.rest_timeout is not None:
            require_nonnegative("rest_timeout", self.rest_timeout)
        positive = (
            "rate",
            "watchdog_margin",
            "max_bend_rate",
            "max_axial_rate",
            "reengage_rate",
            "reengage_axial_rate",
            "max_bend",
        )
        for name in ("kp_bend", "kd_bend", "kp_axial", "kd_axial", "velocity_filter", *positive):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0) or (name in positive and value <= 0):
                raise ValueError(
                    f"{name} must be a finite {'positive' if name in positive else 'non-negative'} "
                    f"number, got {value!r}"
                )
        for name in ("rate", "max_bend_rate", "max_axial_rate", "reengage_rate"):
            require_rate(name, getattr(self, name))
        require_rate("reengage_axial_rate", self.reengage_axial_rate)
        require_time("watchdog_margin", self.watchdog_margin)
        if self.rest_timeout is not None:
            require_time("rest_timeout", self.rest_timeout, zero=True)
        require_choice("feedforward", self.feedforward, FEEDFORWARDS)
        require_choice("law", self.law, LAWS)
        if self.law == "mpc" and self.feedforward != "none":
            raise ValueError(
                f"feedforward {self.feedforward!r} adds to the PD's pressures; with law 'mpc' the "
                "predictive controller sets them (use feedforward: none)"
            )
        require_positive("model_mass_scale", self.model_mass_scale)
        require_positive("model_stiffness_scale", self.model_stiffness_scale)

    def for_real_time(self, law: str, feedforward: str) -> "SlaveControllerParams":
        """These gains with ``law`` and ``feedforward`` for a program paced to the wall clock:
        the predictive controller's ``deadline``, when unset, becomes the controller period
        1/rate (a solve that would make the update late is not used: the PD's pressures are)."""
        mpc = self.mpc
        if law == "mpc" and mpc.deadline is None:
            mpc = replace(mpc, deadline=1.0 / self.rate)
        return replace(self, law=law, feedforward=feedforward, mpc=mpc)


@TemplateSystem.define("SlaveController_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def SlaveController_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Closed-loop control of the slave to the commanded configuration (2.2.8).

        .. pydrake_system::

            name: SlaveController
            input_ports:
            - command
            - command_age
            - muscle_lengths
            output_ports:
            - pressures
            - error
            - watchdog
            - held_command

        ``command`` (3N): (U, V, s) per section [rad, rad, m] in the slave's range;
        ``command_age`` [s] from the link (stale beyond ``watchdog_timeout`` [s]);
        ``muscle_lengths`` (3N) [m] measured locally (l_s of Fig. 2.7), converted to the slave
        configuration by Table 2.1. Every 1/rate s the controller computes per section
        tau = K (q_cmd - q_rest) + Kp (q_cmd - q_s) - Kd qd_s (spring feedforward, PD; rates by
        filtered differences), muscle forces F = J(d)^-T tau and pressures p = p_rest + F / c_p
        limited to [0, p_max]. Outputs (held between updates): ``pressures`` (3N) [Pa]; ``error``
        (3N) [m], the per-cable errors L(q_cmd) - l_s by eq. 2.6-2.8 in the slave's muscle units;
        ``watchdog`` 1.0 while the command is stale (the last good command is then held), else
        0.0; ``held_command`` (3N) the (U, V, s) command the controller applies.

        Fail-safe rules (unknown means stale): a command is fresh only if its age is finite and
        in [0, watchdog_timeout] and every entry of the command is finite. A NaN, infinite or
        negative age, an age beyond the timeout, or a non-finite command is stale: it is never
        applied, the last good command is held and ``watchdog`` is 1.0. A bad packet never
        raises mid-run (it is a fault of the link, which the loop must survive); non-finite
        ``muscle_lengths`` still raise ValueError, since they are the slave's own measurement
        and mean the simulation itself has failed. Re-engagement: after the watchdog has
        tripped, the held command moves towards the fresh (clipped) command no faster than
        reengage_rate (U, V) [rad/s] and reengage_axial_rate (s) [m/s] until it has caught up;
        only then does it follow the commands directly again. With ``rest_timeout``, a command
        stale for longer than that returns, at the same rates, to rest. Without a trip each fresh
        command is applied at once, up to the slew limit (``max_bend_rate``, ``max_axial_rate``),
        which always holds.
        """

        def _construct(
            self,
            model,
            muscles=MuscleParams(),
            params=SlaveControllerParams(),
            watchdog_timeout=None,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(model, PccModel) or not model.extensible:
                raise ValueError("SlaveController needs an extensible PccModel")
            self.model = model
            self.muscles = muscles
            self.params = params
            self.watchdog_timeout = (
                params.watchdog_margin if watchdog_timeout is None else watchdog_timeout
            )
            """Command age [s] beyond which a command is stale (default ``params.watchdog_margin``,
            a link without delay; ``TeleopConfig.slave_watchdog_timeout()`` in a loop)."""
            require_positive("watchdog_timeout", self.watchdog_timeout)
            N = model.num_sections
            self.N = N
            self._d = np.array([sec.d for sec in model.sections])
            self._J_block = block_tendon_jacobian(self._d)
            self._J_block_inv = np.linalg.inv(self._J_block)  # Table 2.1: (U, V, s) = J^-1 l
            # pressures = p_rest + P_map tau (tau the (U, V, s) forces of every section)
            self._pressure_map = (
                np.linalg.inv(self._J_block.T)
                / np.repeat([muscles.force_per_pressure(i) for i in range(N)], 3)[:, None]
            )
            # Section stiffness for feedforward: n joints of k n / 2 in series, axial k_s.
            self._k_section = np.array(
                [[sec.k_u / 2.0, sec.k_v / 2.0, sec.k_s] for sec in model.sections]
            )
            self._rest = np.array([[0.0, 0.0, sec.length] for sec in model.sections])
            self._limits = np.array([[sec.s_min, sec.s_max] for sec in model.sections])
            gains = np.array([params.kp_bend, params.kp_bend, params.kp_axial])
            self._kp = np.tile(gains, (N, 1))
            self._kd = np.tile([params.kd_bend, params.kd_bend, params.kd_axial], (N, 1))
            self._h = 1.0 / params.rate
            self._reengage_step = (
                np.tile(
                    [params.reengage_rate, params.reengage_rate, params.reengage_axial_rate], (N, 1)
                )
                * self._h
            )
            self._slew_step = (
                np.tile([params.max_bend_rate, params.max_bend_rate, params.max_axial_rate], (N, 1))
                * self._h
            )
            self._reengage_step = np.minimum(self._reengage_step, self._slew_step)
            self._alpha = self._h / (self._h + params.velocity_filter)
            self._command = self.DeclareVectorInputPort("command", 3 * N)
            self._age = self.DeclareVectorInputPort("command_age", 1)
            self._lengths = self.DeclareVectorInputPort("muscle_lengths", 3 * N)
            # Discrete state: [held command, last measured q, filtered rate, pressures, error,
            # watchdog, re-engaging, stale time, started] (started stays the last entry)
            self._sizes = [3 * N, 3 * N, 3 * N, 3 * N, 3 * N, 1, 1, 1, 1]
            self._offsets = np.cumsum([0] + self._sizes)
            initial = np.concatenate(
                [
                    self._rest.ravel(),
                    self._rest.ravel(),
                    np.zeros(3 * N),
                    np.full(3 * N, muscles.p_rest),
                    np.zeros(3 * N),
                    [0.0],
                    [0.0],
                    [0.0],
                    [0.0],
                ]
            )
            self.controller_state = self.DeclareDiscreteState(BasicVector_[T](initial))
            """The one discrete-state group, laid out as ``state_layout()`` gives."""
            self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)
            for name, k in (("pressures", 3), ("error", 4), ("watchdog", 5), ("held_command", 0)):
                a, b = self._offsets[k], self._offsets[k + 1]
                self.DeclareVectorOutputPort(
                    name,
                    b - a,
                    lambda context, output, a=a, b=b: output.SetFromVector(
                        context.get_discrete_state(self.controller_state).CopyToVector()[a:b]
                    ),
                    prerequisites_of_calc={self.xd_ticket()},
                )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.model,
                other.muscles,
                other.params,
                other.watchdog_timeout,
                converter=converter,
            )

        STATE_BLOCKS = (
            "command",
            "measured",
            "rate",
            "pressures",
            "error",
            "watchdog",
            "reengaging",
            "stale_time",
            "started",
        )
        """The blocks of ``controller_state``, in order: held command (3N, the ``held_command``
        output), last measured (U, V, s) (3N), filtered rate (3N), pressures (3N) [Pa], error (3N)
        [m], watchdog (1) (these three are the ``pressures``, ``error`` and ``watchdog``
        outputs), the re-engaging flag (1: the watchdog has tripped and the held command has not
        yet caught up with the fresh ones), the time the command has been stale (1) [s] and the
        started flag (1: after the first update)."""

        def state_layout(self) -> dict[str, slice]:
            """{block name: slice of ``controller_state``} for the ``STATE_BLOCKS``; e.g.
            ``state_layout()["error"]`` are the rows the ``error`` output reads."""
            o = self._offsets
            return {
                name: slice(int(o[k]), int(o[k + 1])) for k, name in enumerate(self.STATE_BLOCKS)
            }

        def slave_configuration(self, muscle_lengths: np.ndarray) -> np.ndarray:
            """(N, 3) slave (U, V, s) from muscle lengths by Table 2.1 (linear: J^-1 l)."""
            return (self._J_block_inv @ np.asarray(muscle_lengths)).reshape(self.N, 3)

        def pressures_for(self, q_cmd: np.ndarray, q_s: np.ndarray, qd_s: np.ndarray) -> np.ndarray:
            """Muscle pressures [Pa] (3N) from the control law, limited to [0, p_max]."""
            tau = (
                self._k_section * (q_cmd - self._rest) + self._kp * (q_cmd - q_s) - self._kd * qd_s
            )
            p = self.muscles.p_rest + self._pressure_map @ tau.ravel()
            return np.clip(p, 0.0, self.muscles.p_max)

        def is_fresh(self, age: float, command: np.ndarray) -> bool:
            """True if a ``command`` (3N) of this ``age`` [s] may be applied: the age is finite and
            in [0, watchdog_timeout] and every entry of the command is finite (float or
            AutoDiffXd values). Anything else, NaN included, is stale."""
            a = numeric_value(age)
            return (
                a is not None
                and math.isfinite(a)
                and 0.0 <= a <= self.watchdog_timeout
                and all_finite(command)
            )

        @staticmethod
        def _step_towards(held, target, step):
            """``held`` moved one ``step`` towards ``target`` ((N, 3) each; entries within a step
            land on the target), and the gap before the move (decided on the values)."""
            gap = values(target - held)
            moved = np.where(gap > step, held + step, np.where(gap < -step, held - step, target))
            return moved, gap

        def slew(self, held: np.ndarray, target: np.ndarray) -> np.ndarray:
            """The held command after one update towards ``target`` ((N, 3) each) under the slew
            limit (``max_bend_rate``, ``max_axial_rate``)."""
            return self._step_towards(held, target, self._slew_step)[0]

        def reengage(self, held: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, bool]:
            """(held command, still re-engaging) after one update of the bounded ramp from
            ``held`` towards ``target`` ((N, 3) each; reengage rate / rate per update)."""
            moved, gap = self._step_towards(held, target, self._reengage_step)
            return moved, bool((np.abs(gap) > self._reengage_step).any())

        def _update(self, context, discrete_state):
            x = context.get_discrete_state(self.controller_state).CopyToVector()
            o = self._offsets
            held, last_q, rate = (x[o[k] : o[k + 1]].reshape(self.N, 3) for k in range(3))
            reengaging = x[o[6]] > 0.5  # a 0/1 flag (robust to perturbed states, e.g. differencing)
            stale_time = x[o[7]]
            started = x[o[8]] > 0
            age = self._age.Eval(context)[0]
            command = np.asarray(self._command.Eval(context))
            lengths = np.asarray(self._lengths.Eval(context))
            if not all_finite(lengths):
                raise ValueError(
                    f"SlaveController input port 'muscle_lengths' is not finite: {values(lengths)}"
                )
            stale = not self.is_fresh(age, command)
            if stale:
                reengaging = True  # hold now; ramp towards the commands once they are fresh again
                stale_time = stale_time + self._h
                if (
                    self.params.rest_timeout is not None
                    and numeric_value(stale_time) > self.params.rest_timeout
                ):
                    held = self.reengage(held, self._rest)[0]
            else:
                stale_time = 0.0
                target = command.reshape(self.N, 3).copy()
                target[:, :2] = np.clip(target[:, :2], -self.params.max_bend, self.params.max_bend)
                target[:, 2] = np.clip(target[:, 2], self._limits[:, 0], self._limits[:, 1])
                if reengaging:
                    held, reengaging = self.reengage(held, target)
                else:
                    held = self.slew(held, target)
            q_s = self.slave_configuration(lengths)
            if started:
                rate = (1 - self._alpha) * rate + self._alpha * (q_s - last_q) / self._h
            pressures = self.pressures_for(held, q_s, rate)
            error = self._J_block @ held.ravel() - lengths  # L(q_cmd) - l_s, eq. 2.6-2.8
            discrete_state.get_mutable_vector(self.controller_state).SetFromVector(
                np.concatenate(
                    [
                        held.ravel(),
                        q_s.ravel(),
                        rate.ravel(),
                        pressures,
                        error,
                        [1.0 if stale else 0.0],
                        [1.0 if reengaging else 0.0],
                        [stale_time],
                        [1.0],
                    ]
                )
            )

    return Impl


SlaveController = SlaveController_[None]


@dataclass
class SurfaceParams:
    """A compliant, frictionless plane: contact force k * penetration + b * penetration rate."""

    point: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """A point on the plane [m] (base frame)."""
    normal: list[float] = field(default_factory=lambda: [-1.0, 0.0, 0.0])
    """Unit normal pointing into the free side; the solid lies opposite it."""
    stiffness: float = 3000.0
    """Contact stiffness [N/m] per backbone point."""
    damping: float = 30.0
    """Contact damping [N s/m] per backbone point (only while penetrating, never pulling)."""
    radius: list[float] = field(default_factory=list)
    """Per backbone point, the backbone's radius [m] to add to the point's clearance; () = 0."""
    since: Optional[float] = None
    """The plane exists from this time on [s] (None: from the start)."""
    until: Optional[float] = None
    """The plane is gone from this time on [s] (None: never)."""

    def __post_init__(self):
        require_fields(self, skip=("since", "until"))
        for name in ("since", "until"):
            if getattr(self, name) is not None:
                require(name, getattr(self, name), accepted="a finite time [s] or None")
        if self.since is not None and self.until is not None and not self.since < self.until:
            raise ValueError(
                f"since must be before until, got since={self.since}, until={self.until}"
            )
        n = np.asarray(self.normal, dtype=float)
        if n.shape != (3,) or not np.isclose(np.linalg.norm(n), 1.0):
            raise ValueError(f"normal must be a unit 3-vector, got {self.normal}")
        if not (self.stiffness > 0 and self.damping >= 0):
            raise ValueError("stiffness must be > 0 and damping >= 0")


@TemplateSystem.define("PlanarSurface_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def PlanarSurface_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Compliant unilateral contact between a PCC robot's backbone points and a plane.

        .. pydrake_system::

            name: PlanarSurface
            input_ports:
            - state
            output_ports:
            - generalized_force
            - contact_force

        ``state`` is the PccPlant's [q; qd]. Each segment tip (the backbone points after the
        base) that penetrates the plane by delta > 0 is pushed out along the normal with
        max(0, k delta + b delta_dot) [N]; ``generalized_force`` (nq) = sum J_k^T f_k, for the
        plant's ``external_forces``; ``contact_force`` (1) the total normal force [N]. Outside
        [``since``, ``until``) the plane is absent (both zero).
        Kinematics from Drake's multibody algebra on an internal MultibodyPlant and context of
        the system's scalar type (float or AutoDiffXd: ``ToAutoDiffXd`` carries derivatives
        through the contact; which points touch is decided on the values).
        """

        def _construct(self, model, params=SurfaceParams(), converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._copy_arguments = dict(model=model, params=params)
            from pydrake.multibody.tree import JacobianWrtVariable

            from continuum_drake.pcc.multibody_chain import (
                DeclarePlantScratch,
                internal_plant,
                multibody_projection,
                segment_end_offset,
            )

            self.model = model
            self.params = params
            plant = internal_plant(model)
            if T != float:
                plant = plant.ToScalarType[T]()
            self._plant = plant
            # The plant's context for the contact kinematics: one per context of this system.
            self._scratch_entry = DeclarePlantScratch(self, plant)
            self._P, self._p0 = multibody_projection(model)
            self._frames = [
                self._plant.GetBodyByName(f"seg{j}").body_frame() for j in range(model.num_segments)
            ]
            self._tip_length = segment_end_offset(
                model
            )  # from body seg{j}'s frame to the segment's end
            self._tips = [np.array([[0.0], [0.0], [length]]) for length in self._tip_length]
            if T != float:
                self._tips = [
                    np.array([[T(v)] for v in tip.ravel()], dtype=object) for tip in self._tips
                ]
            self._normal = np.asarray(params.normal, dtype=float)
            self._offset = float(self._normal @ np.asarray(params.point, dtype=float))
            self._radius = (
                np.zeros(model.num_segments)
                if not params.radius
                else np.asarray(params.radius, dtype=float)
            )
            if self._radius.shape != (model.num_segments,):
                raise ValueError(
                    f"radius needs one value per backbone point ({model.num_segments})"
                )
            self._wrt = JacobianWrtVariable.kV
            nq = model.nq
            self._P2 = np.block(
                [[self._P, np.zeros_like(self._P)], [np.zeros_like(self._P), self._P]]
            )
            self._p02 = np.concatenate([self._p0, np.zeros_like(self._p0)])
            self._zero = np.array([T(0.0)] * nq, dtype=float if T == float else object)
            self._zero_total = T(0.0)
            self._poses = self._plant.get_body_poses_output_port()
            self._body_indices = [
                int(self._plant.GetBodyByName(f"seg{j}").index()) for j in range(model.num_segments)
            ]
            self._state = self.DeclareVectorInputPort("state", 2 * nq)
            self.DeclareVectorOutputPort("generalized_force", BasicVector_[T](nq), self._calc_force)
            self.DeclareVectorOutputPort("contact_force", BasicVector_[T](1), self._calc_total)

        def _contacts(self, context):
            x = self._state.Eval(context)
            if not all_finite(x):
                raise system_error(
                    self, "input port 'state' is not finite", context, str(values(x))
                )
            t, since, until = (
                numeric_value(context.get_time()),
                self.params.since,
                self.params.until,
            )
            if (since is not None and t < since) or (until is not None and t >= until):
                return self._zero, self._zero_total
            plant, pc = self._plant, plant_scratch(self._scratch_entry, context).context
            plant.SetPositionsAndVelocities(pc, self._P2 @ x + self._p02)
            poses = self._poses.Eval(pc)
            X = np.array([poses[i].GetAsMatrix34() for i in self._body_indices])  # (S, 3, 4)
            tips = X[:, :, 3] + X[:, :, 2] * self._tip_length[:, None]
            depths = self._offset + self._radius - tips @ self._normal
            touching = values(depths) > 0  # decided on the values (AutoDiffXd: the active set)
            if not touching.any():
                return self._zero, self._zero_total
            tau, total = self._zero, self._zero_total
            world = plant.world_frame()
            for k in np.flatnonzero(touching):
                J = (
                    plant.CalcJacobianTranslationalVelocity(
                        pc, self._wrt, self._frames[k], self._tips[k], world, world
                    )
                    @ self._P
                )
                rate = -self._normal @ (J @ x[self.model.nq :])
                force = self.params.stiffness * depths[k] + self.params.damping * rate
                if not numeric_value(force) > 0:  # max(0, force): a plane never pulls
                    force = self._zero_total
                tau = tau + J.T @ (force * self._normal)
                total = total + force
            return tau, total

        def _calc_force(self, context, output):
            output.SetFromVector(self._contacts(context)[0])

        def _calc_total(self, context, output):
            output.SetFromVector([self._contacts(context)[1]])

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, **other._copy_arguments, converter=converter)

    return Impl


PlanarSurface = PlanarSurface_[None]
