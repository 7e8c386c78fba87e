"""``PccKalmanFilter``: an extended Kalman filter of a PCC robot's state [q; qd] from its
sensors, through the PCC model (the dynamic estimation that 3.5 and 5.1.3 ask for;
docs/estimation.md)."""

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from continuum_drake.errors import system_error
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.multibody_chain import (
    DeclarePlantScratch,
    PlantScratch,
    plant_scratch,
    projected_dynamics,
)
from continuum_drake.sensing.config import SensorConfig, SensorSuiteConfig
from continuum_drake.sensing.imu import ChainJacobians, SensorKinematics
from continuum_drake.validation import (
    require_fields,
    require_instance,
    require_int,
    require_positive,
    require_rate,
)

MEASUREMENTS = ("encoders", "gyros", "accelerometers", "marker")
"""The sensor channels the filter fuses (the pressures give its ``tau`` through the muscles)."""


@dataclass
class KalmanConfig:
    """The filter's own settings: ``rate`` [Hz] of its predict-and-update, the white
    acceleration noise ``process_noise`` [rad/s^2 or m/s^2 per coordinate] that stands for
    what the model's step leaves out, the random walk ``force_walk`` [N m/s^0.5 or N/s^0.5 per
    coordinate] of the external generalized force the filter estimates with the state (contact,
    and a wrong model's error), and the initial standard deviations of q [rad, m], qd [rad/s,
    m/s] and that force [N m, N] about the straight rest state with no force."""

    rate: float = 250.0
    process_noise: float = 30.0
    """The acceleration's standard deviation over one update [rad/s^2, m/s^2] (its spectral
    density is process_noise^2 / rate)."""
    initial_q_std: float = 0.05
    initial_qd_std: float = 0.1
    acceleration_std: float = 0.1
    """What the accelerometers' model leaves out [m/s^2]: the filter reads them as gravity's
    direction plus the model's acceleration, whose error (and whose derivatives in q and qd,
    not linearised) this standard deviation adds to their noise."""
    force_walk: float = 0.3
    initial_force_std: float = 0.3
    gravity_stiffness_updates: int = 5
    """Updates between evaluations of gravity's stiffness -d tau_g / d q (nq + 1 gravity
    evaluations; it enters the linearisation only, and changes slowly)."""

    def __post_init__(self):
        require_fields(self)
        require_rate("rate", self.rate)
        for name in (
            "process_noise",
            "initial_q_std",
            "initial_qd_std",
            "acceleration_std",
            "force_walk",
            "initial_force_std",
        ):
            require_positive(name, getattr(self, name))
        require_int("gravity_stiffness_updates", self.gravity_stiffness_updates, 1, 10**6)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3) with broadcasting: numpy's cross without its overhead."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def finite(array: np.ndarray) -> bool:
    """Whether every entry of ``array`` is finite (one sum: a NaN or an infinity makes it
    non-finite)."""
    return math.isfinite(array.sum())


def measurement_variance(config: SensorConfig) -> float:
    """What a reading's error variance is taken to be: noise^2 + quantization^2 / 12 (never
    below 1e-12)."""
    return max(config.noise**2 + config.quantization**2 / 12.0, 1e-12)


@dataclass
class Linearisation:
    """The model about one estimate x = [q; qd; f] under ``tau``: the mass matrix ``M`` and
    its inverse, the accelerations ``qdd`` (their derivatives follow from M^-1; Coriolis
    derivatives neglected), ``gravity_stiffness`` (-d tau_g / d q) and the sensors'
    ``jacobians``."""

    x: np.ndarray
    tau: np.ndarray
    M: np.ndarray
    qdd: np.ndarray
    mass_inverse: np.ndarray
    """M^-1: the accelerations' derivatives are -M^-1 (K + gravity_stiffness) in q, -M^-1 D
    in qd and M^-1 in f."""
    gravity_stiffness: np.ndarray
    jacobians: ChainJacobians
    net_force: np.ndarray
    """tau + f - C qd + tau_g - K (q - q_rest) - D qd at x [N m, N]."""
    step_inverse: np.ndarray
    """(M + h D + h^2 K)^-1: the semi-implicit step's matrix."""


class PccKalmanFilter(LeafSystem):
    """Extended Kalman filter of x = [q; qd; f] of ``model`` (``PccModel``; its parameters may
    differ from the plant's): the state and the external generalized force f [N m, N] that acts
    on it (contact, or what a wrong model misses), a random walk of ``config.force_walk``.

    .. pydrake_system::

        name: PccKalmanFilter
        input_ports:
        - tau
        - <channel> (one per fused channel of ``sensors``)
        - <channel>_sequence
        output_ports:
        - state
        - covariance
        - q_std
        - external_force
        - external_force_std
        - tendon_lengths
        - section_bends
        - tip_position

    Its outputs are the posterior at the context's time: the stored prior fused with the
    readings at its inputs that are new since the last fusion (the outputs are direct
    feedthrough of the sensor inputs, so that a controller ticking with the sensors reads the
    estimate of that tick's readings, as an embedded estimator and controller do). Every
    1/``config.rate`` s the update stores that posterior predicted one step ahead with the
    model's semi-implicit step (the plant's discrete step: (M + h D + h^2 K) qd+ = M qd + h (tau
    + f - C qd - G - K (q - q_rest)), q+ = q + h qd+) under the ``tau`` input (the actuators'
    generalized force [N m, N], from the measured pressures), its Jacobian with M, D, K and the
    gravity stiffness, and P+ = F P F^T + Q (white acceleration noise ``process_noise``). A
    slower or delayed channel, such as the marker, is fused as if taken at its delivery.

    Fused, in one update, are the enabled channels of ``sensors`` (``SensorSuiteConfig``;
    ``MEASUREMENTS``) whose ``<channel>_sequence`` input has advanced since the last fusion:
    ``encoders`` muscle lengths [m] (linear in q), ``gyros`` [rad/s] (linear in qd),
    ``accelerometers`` [m/s^2] (the specific force at the model's acceleration, linearised
    through gravity and the model's qdd) and ``marker`` (tip position [m]). Measurement
    variances come from the channels' noise and quantisation. Outputs: ``state`` [q; qd],
    ``covariance`` (2nq x 2nq, row-major, of [q; qd]), ``q_std`` (nq), ``external_force`` f
    (nq), ``external_force_std`` (nq), and the muscle lengths [m] and section bends of the
    estimate, and its tip [m] (``tendon_lengths``, ``section_bends``, ``tip_position``: the
    plant's ports of those names). State
    [prior x, P, last fused sequences, gravity's stiffness] lives in the Context; the
    posterior is a cache entry of it and the inputs.
    """

    def __init__(
        self,
        model: PccModel,
        sensors: SensorSuiteConfig,
        config: Optional[KalmanConfig] = None,
        initial_q: Optional[np.ndarray] = None,
    ) -> None:
        LeafSystem.__init__(self)
        config = KalmanConfig() if config is None else config
        require_instance("model", model, PccModel)
        self._tendon_map = model.tendon_map
        require_instance("sensors", sensors, SensorSuiteConfig)
        require_instance("config", config, KalmanConfig)
        self.model, self.sensors, self.config = model, sensors, config
        self.channels = tuple(c for c in MEASUREMENTS if getattr(sensors, c).enabled)
        if not self.channels:
            raise ValueError(f"sensors must enable at least one of {MEASUREMENTS}")
        for channel in self.channels:
            if getattr(sensors, channel).rate > config.rate * (1 + 1e-9):
                raise ValueError(
                    f"sensors.{channel}.rate ({getattr(sensors, channel).rate:g} Hz) must be at "
                    f"most the filter's rate ({config.rate:g} Hz): it fuses one reading per update"
                )
        self.kinematics = kin = SensorKinematics(model)
        nq = model.nq
        self.nq, self.n, self.h = nq, 3 * nq, 1.0 / config.rate
        sizes = {
            "encoders": 3 * model.num_sections,
            "gyros": 3 * kin.count,
            "accelerometers": 3 * kin.count,
            "marker": 3,
        }
        self._tau = self.DeclareVectorInputPort("tau", nq)
        self._inputs = {}
        for channel in self.channels:
            variance = measurement_variance(getattr(sensors, channel))
            if channel == "accelerometers":
                variance += config.acceleration_std**2
            self._inputs[channel] = (
                self.DeclareVectorInputPort(channel, sizes[channel]),
                self.DeclareVectorInputPort(f"{channel}_sequence", 1),
                np.full(sizes[channel], variance),
            )
        q0 = (
            model.rest_q.copy()
            if initial_q is None
            else model.check_coordinates("initial_q", initial_q)
        )
        std = np.concatenate(
            [
                np.full(nq, config.initial_q_std),
                np.full(nq, config.initial_qd_std),
                np.full(nq, config.initial_force_std),
            ]
        )
        n, k = self.n, len(self.channels)
        # [prior x (3 nq), P (3 nq x 3 nq), last fused sequences (k), gravity's stiffness
        #  (nq x nq) and the updates since it was evaluated (1)]
        self._layout = np.cumsum([0, n, n * n, k, nq * nq, 1])
        x0 = np.concatenate(
            [
                q0,
                np.zeros(2 * nq),
                np.diag(std**2).ravel(),
                np.zeros(k + nq * nq),
                [config.gravity_stiffness_updates],  # due at the first update
            ]
        )
        self.filter_state = self.DeclareDiscreteState(BasicVector(x0))
        self._scratch = DeclarePlantScratch(self, kin.plant)
        self._posterior = self.DeclareCacheEntry(
            "posterior",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(Posterior(x0[:n], np.diag(std**2), None)),
                calc=self._calc_posterior,
            ),
            prerequisites_of_calc={self.all_input_ports_ticket(), self.xd_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self.h, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)  # one update on demand
        ticket = {self._posterior.ticket()}
        m = 2 * nq
        self.DeclareVectorOutputPort(
            "state", m, lambda c, o: o.SetFromVector(self._x(c)[:m]), ticket
        )
        self.DeclareVectorOutputPort(
            "covariance",
            m * m,
            lambda c, o: o.SetFromVector(self._covariance(c)[:m, :m].ravel()),
            ticket,
        )
        self.DeclareVectorOutputPort(
            "q_std",
            nq,
            lambda c, o: o.SetFromVector(np.sqrt(np.diag(self._covariance(c))[:nq])),
            ticket,
        )
        self.DeclareVectorOutputPort(
            "external_force",
            nq,
            lambda c, o: o.SetFromVector(self._x(c)[m:n]),
            ticket,
        )
        self.DeclareVectorOutputPort(
            "external_force_std",
            nq,
            lambda c, o: o.SetFromVector(np.sqrt(np.diag(self._covariance(c))[m:])),
            ticket,
        )
        self.DeclareVectorOutputPort(
            "tendon_lengths",
            3 * model.num_sections,
            lambda c, o: o.SetFromVector(model.tendon_lengths(self._x(c)[:nq])),
            ticket,
        )
        self.DeclareVectorOutputPort(
            "tip_position",
            3,
            lambda c, o: o.SetFromVector(model.tip_position(self._x(c)[:nq])),
            ticket,
        )
        bends = model.section_bends(model.rest_q).size
        self.DeclareVectorOutputPort(
            "section_bends",
            bends,
            lambda c, o: o.SetFromVector(model.section_bends(self._x(c)[:nq]).ravel()),
            ticket,
        )
        a, h, I = config.process_noise**2, self.h, np.eye(nq)
        Z = np.zeros((nq, nq))
        # Continuous white acceleration of spectral density a h over the step (Bar-Shalom's
        # CWNA): unlike piecewise-constant acceleration (h^4 / 4), the position noise is not
        # all implied by the velocity's, which the gyros measure.
        self._Q = np.block(
            [
                [I * a * h**4 / 3, I * a * h**3 / 2, Z],
                [I * a * h**3 / 2, I * a * h**2, Z],
                [Z, Z, I * config.force_walk**2 * h],
            ]
        )
        self._K, self._D = np.diag(model.stiffness), np.diag(model.damping)
        T = self._tendon_map
        self._encoders_jacobian = np.hstack([T, np.zeros((T.shape[0], 2 * nq))])
        self._encoders_jacobian.flags.writeable = False

    def posterior(self, context: Context) -> "Posterior":
        """The estimate at the context's time (``Posterior``: x = [q; qd; f], P, and the
        linearisation it was fused about)."""
        return self._posterior.Eval(context)

    def prior(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """The stored prior (x = [q; qd; f], P) of ``context``: before any reading, the
        initial estimate."""
        stored = context.get_discrete_state(self.filter_state).get_value()
        a, b = self._layout[1:3]
        return stored[:a].copy(), stored[a:b].reshape(self.n, self.n).copy()

    def measurement_variances(self, channel: str) -> np.ndarray:
        """The variance the filter takes each entry of ``channel``'s readings to have."""
        if channel not in self._inputs:
            raise ValueError(f"channel must be one of {self.channels}, got {channel!r}")
        return self._inputs[channel][2].copy()

    def _x(self, context):
        return self.posterior(context).x

    def _covariance(self, context):
        return self.posterior(context).P

    # ---------------------------------------------------------------- the model
    def gravity_stiffness(self, scratch: PlantScratch, q: np.ndarray) -> np.ndarray:
        """-d tau_g / d q (nq x nq) by forward differences (nq + 1 gravity evaluations)."""
        kin, plant, ctx = self.kinematics, self.kinematics.plant, scratch.context
        nq, step = self.nq, 1e-7
        positions = kin.P @ q + kin.p0
        plant.SetPositions(ctx, positions)
        base = kin.P.T @ plant.CalcGravityGeneralizedForces(ctx)
        columns = np.empty((nq, nq))
        for i in range(nq):
            plant.SetPositions(ctx, positions + step * kin.P[:, i])
            columns[:, i] = -(kin.P.T @ plant.CalcGravityGeneralizedForces(ctx) - base) / step
        return columns

    def _net_force(self, q, qd, f, tau, bias):
        model = self.model
        return tau + f - bias - model.stiffness * (q - model.rest_q) - model.damping * qd

    def linearise(
        self,
        scratch: PlantScratch,
        x: np.ndarray,
        tau: np.ndarray,
        gravity_stiffness: Optional[np.ndarray] = None,
    ) -> Linearisation:
        """The model and the sensors' Jacobians about ``x`` = [q; qd; f] under ``tau``
        (``gravity_stiffness``: -d tau_g / d q near x, computed when not given)."""
        nq, kin, h = self.nq, self.kinematics, self.h
        q, qd, f = x[:nq], x[nq : 2 * nq], x[2 * nq :]
        M, coriolis, gravity = projected_dynamics(kin.plant, scratch.context, kin.P, kin.p0, q, qd)
        jacobians = kin.jacobians(scratch, q, qd, state_set=True)  # before G moves the plant
        # Both inverses from one LAPACK call: M^-1 and the semi-implicit step's matrix's.
        Minv, step_inverse = np.linalg.inv(np.stack([M, M + h * self._D + h * h * self._K]))
        G = self.gravity_stiffness(scratch, q) if gravity_stiffness is None else gravity_stiffness
        net = self._net_force(q, qd, f, tau, coriolis - gravity)
        return Linearisation(
            x=x,
            tau=tau,
            M=M,
            qdd=Minv @ net,
            mass_inverse=Minv,
            gravity_stiffness=G,
            jacobians=jacobians,
            net_force=net,
            step_inverse=step_inverse,
        )

    def transition(self, x: np.ndarray, lin: Linearisation) -> tuple[np.ndarray, np.ndarray]:
        """(x+, F): the model's semi-implicit step from ``x`` (the estimate ``lin`` was made
        about, or one near it: the forces are corrected to first order, Coriolis' change
        neglected) under ``lin.tau``, and its Jacobian F = d x+ / d x."""
        nq, h = self.nq, self.h
        q, qd, f = x[:nq], x[nq : 2 * nq], x[2 * nq :]
        dx = x - lin.x
        stiffness = self._K + lin.gravity_stiffness
        # (M + h D + h^2 K) qd+ = M qd + h (net force without damping at qd)
        net = lin.net_force + self._D @ lin.x[nq : 2 * nq] - stiffness @ dx[:nq] + dx[2 * nq :]
        Ainv = lin.step_inverse
        qd_next = Ainv @ (lin.M @ qd + h * net)
        x_next = np.concatenate([q + h * qd_next, qd_next, f])
        dqd_dq = -h * Ainv @ stiffness
        dqd_dqd = Ainv @ lin.M
        dqd_df = h * Ainv
        F = np.eye(self.n)
        F[:nq, :nq] += h * dqd_dq
        F[:nq, nq : 2 * nq] = h * dqd_dqd
        F[:nq, 2 * nq :] = h * dqd_df
        F[nq : 2 * nq, :nq] = dqd_dq
        F[nq : 2 * nq, nq : 2 * nq] = dqd_dqd
        F[nq : 2 * nq, 2 * nq :] = dqd_df
        return x_next, F

    @property
    def process_noise_covariance(self) -> np.ndarray:
        """Q (3 nq x 3 nq): the covariance one step adds (white acceleration, and the force's
        random walk)."""
        return self._Q.copy()

    def predict(
        self, x: np.ndarray, P: np.ndarray, lin: Linearisation
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x-, P-) one step ahead of ``x`` (``transition``): P- = F P F^T + Q."""
        x_next, F = self.transition(x, lin)
        return x_next, F @ P @ F.T + self._Q

    # ---------------------------------------------------------------- measurements
    def measure(self, channel: str, lin: Linearisation) -> tuple[np.ndarray, np.ndarray]:
        """(predicted reading, its Jacobian d reading / d x) of ``channel`` about ``lin``."""
        nq, jac, x = self.nq, lin.jacobians, lin.x
        q, qd = x[:nq], x[nq : 2 * nq]
        if channel == "encoders":
            return self.model.tendon_lengths(q), self._encoders_jacobian
        H = np.zeros((3 * (1 if channel == "marker" else self.kinematics.count), self.n))
        if channel == "gyros":
            H[:, nq : 2 * nq] = jac.gyro
            return jac.gyro @ qd, H
        if channel == "accelerometers":
            J = jac.point  # the dynamic part, through the model's qdd
            reading = jac.static_specific_forces + jac.velocity_specific_forces + J @ lin.qdd
            # Gravity's part f = -R^T g turns with the segment: df/dq = [f]x J_B (J_B: the
            # gyros' Jacobian, the body-frame angular velocity per qd).
            # [f]x J_B, column by column: f x J_B[:, i] = -J_B[:, i] x f
            static = jac.static_specific_forces.reshape(-1, 1, 3)
            J_B = jac.gyro.reshape(-1, 3, nq).transpose(0, 2, 1)  # (count, nq, 3)
            JM = J @ lin.mass_inverse  # d reading / d f
            H[:, :nq] = -JM @ (self._K + lin.gravity_stiffness) - cross(J_B, static).transpose(
                0, 2, 1
            ).reshape(-1, nq)
            H[:, nq : 2 * nq] = -JM * self.model.damping
            H[:, 2 * nq :] = JM
            return reading, H
        H[:, :nq] = jac.tip_jacobian
        return jac.tip, H

    @staticmethod
    def fuse(
        x: np.ndarray,
        P: np.ndarray,
        z: np.ndarray,
        predicted: np.ndarray,
        H: np.ndarray,
        variances: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x, P) after fusing readings z with independent errors of ``variances`` (Joseph
        form)."""
        PHt = P @ H.T
        S = H @ PHt
        S.flat[:: len(S) + 1] += variances
        gain = np.linalg.solve(S, PHt.T).T
        x = x + gain @ (z - predicted)
        I_KH = -gain @ H
        I_KH.flat[:: len(x) + 1] += 1.0
        P = I_KH @ P @ I_KH.T + (gain * variances) @ gain.T
        return x, 0.5 * (P + P.T)

    def _calc_posterior(self, context, value):
        n, nq = self.n, self.nq
        stored = context.get_discrete_state(self.filter_state).get_value()
        a, b, c, d = self._layout[1:-1]
        x, P, last, G, age = (
            stored[:a],
            stored[a:b].reshape(n, n),
            stored[b:c].copy(),
            stored[c:d],
            stored[d:],
        )
        scratch = plant_scratch(self._scratch, context)
        if age[0] >= self.config.gravity_stiffness_updates:
            G = self.gravity_stiffness(scratch, x[:nq])
        else:
            G = G.reshape(nq, nq)
        tau = self._tau.Eval(context)
        if not finite(tau):
            raise system_error(self, "input port 'tau' is not finite", context)
        lin = self.linearise(scratch, x, tau, G)
        readings, predictions, rows, variances = [], [], [], []
        for k, channel in enumerate(self.channels):
            port, sequence_port, variance = self._inputs[channel]
            sequence = sequence_port.Eval(context)[0]
            if sequence <= last[k]:
                continue
            z = port.Eval(context)
            if not finite(z):
                continue  # a lost reading (a marker out of view): predict only
            predicted, H = self.measure(channel, lin)
            readings.append(z)
            predictions.append(predicted)
            rows.append(H)
            variances.append(variance)
            last[k] = sequence
        if readings:
            try:
                x, P = self.fuse(
                    x,
                    P,
                    np.concatenate(readings),
                    np.concatenate(predictions),
                    np.vstack(rows),
                    np.concatenate(variances),
                )
            except np.linalg.LinAlgError as error:
                raise system_error(self, f"diverged ({error})", context) from None
        if not (finite(x) and finite(P)):
            raise system_error(self, "diverged", context)
        value.set_value(Posterior(x, P, lin, last))

    def _update(self, context, discrete_state):
        # The posterior now, predicted to the next update under the tau at the input now.
        posterior = self.posterior(context)
        lin = posterior.linearisation
        x, P = self.predict(posterior.x, posterior.P, lin)
        if not (finite(x) and finite(P)):
            raise system_error(self, "diverged", context)
        stored = context.get_discrete_state(self.filter_state).get_value()
        age = stored[-1]
        age = 1.0 if age >= self.config.gravity_stiffness_updates else age + 1.0
        discrete_state.get_mutable_vector(self.filter_state).SetFromVector(
            np.concatenate([x, P.ravel(), posterior.last, lin.gravity_stiffness.ravel(), [age]])
        )


@dataclass
class Posterior:
    """``PccKalmanFilter``'s estimate at one time: ``x`` = [q; qd; f], its covariance ``P``,
    the ``linearisation`` it was fused about and the ``last`` fused sequence numbers."""

    x: np.ndarray
    P: np.ndarray
    linearisation: Optional[Linearisation]
    last: Optional[np.ndarray] = None


def normalised_error_squared(state: np.ndarray, truth: np.ndarray, covariance: np.ndarray) -> float:
    """NEES (x - x_true)^T P^-1 (x - x_true) of one estimate (chi-square with len(x) degrees
    of freedom when the filter is consistent)."""
    e = np.asarray(state, dtype=float) - np.asarray(truth, dtype=float)
    n = e.size
    P = np.asarray(covariance, dtype=float).reshape(n, n)
    return float(e @ np.linalg.solve(P, e))


__all__ = [
    "MEASUREMENTS",
    "KalmanConfig",
    "Linearisation",
    "PccKalmanFilter",
    "Posterior",
    "measurement_variance",
    "normalised_error_squared",
]
