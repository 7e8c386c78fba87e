"""``PccKalmanFilter``: an extended Kalman filter of a PCC robot's state [q; qd] from its
sensors, through the PCC model (the dynamic estimation that 3.5 and 5.1.3 ask for;
docs/estimation.md)."""

from dataclasses import dataclass
from typing import Optional

import numpy as np
import scipy.linalg
from pydrake.systems.framework import BasicVector, LeafSystem

from continuum_drake.pcc import PccModel
from continuum_drake.pcc.multibody_chain import (
    DeclarePlantScratch,
    PlantScratch,
    plant_scratch,
    projected_dynamics,
)
from continuum_drake.sensing.config import SensorConfig, SensorSuiteConfig
from continuum_drake.sensing.imu import SensorKinematics
from continuum_drake.validation import (
    require_fields,
    require_instance,
    require_positive,
    require_rate,
)

MEASUREMENTS = ("encoders", "gyros", "accelerometers", "marker")
"""The sensor channels the filter fuses (the pressures give its ``tau`` through the muscles)."""


@dataclass
class KalmanConfig:
    """The filter's own settings: ``rate`` [Hz] of its predict-and-update, the white
    acceleration noise ``process_noise`` [rad/s^2 or m/s^2 per coordinate] that stands for
    everything the model does not know (wrong parameters, contact), and the initial standard
    deviations of q [rad, m] and qd [rad/s, m/s] about the straight rest state."""

    rate: float = 250.0
    process_noise: float = 100.0
    initial_q_std: float = 0.05
    initial_qd_std: float = 0.1
    acceleration_std: float = 1.0
    """What the accelerometers' model leaves out [m/s^2]: the filter reads them as gravity's
    direction plus the model's acceleration, whose error (and whose derivatives in q and qd,
    not linearised) this standard deviation adds to their noise."""

    def __post_init__(self):
        require_fields(self)
        require_rate("rate", self.rate)
        for name in ("process_noise", "initial_q_std", "initial_qd_std", "acceleration_std"):
            require_positive(name, getattr(self, name))


def measurement_variance(config: SensorConfig) -> float:
    """What a reading's error variance is taken to be: noise^2 + quantization^2 / 12 (never
    below 1e-12)."""
    return max(config.noise**2 + config.quantization**2 / 12.0, 1e-12)


class PccKalmanFilter(LeafSystem):
    """Extended Kalman filter of x = [q; qd] of ``model`` (``PccModel``; its parameters may
    differ from the plant's: ``KalmanConfig.process_noise`` covers the difference).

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

    Every 1/``config.rate`` s it fuses the readings taken at its previous update (sensors at the
    filter's rate sample then, and their readings arrive one period later; a slower or delayed
    channel, such as the marker, is fused as if it had been taken then too) into its prediction
    for that time, then predicts to now with the model's semi-implicit step (the plant's
    discrete step: (M + h D + h^2 K) qd+ = M qd + h (tau - C qd - G - K (q - q_rest)),
    q+ = q + h qd+) under
    the ``tau`` input of that update (the actuators' generalized force [N m, N], from the
    measured pressures), its Jacobian with M, D, K and the gravity stiffness (Coriolis
    derivatives neglected), and P+ = F P F^T + Q (white acceleration noise).

    Fused are the enabled channels of ``sensors`` (``SensorSuiteConfig``; ``MEASUREMENTS``)
    whose ``<channel>_sequence`` input has advanced since the last fusion (Joseph form):
    ``encoders`` muscle lengths [m] (linear in q), ``gyros`` [rad/s] (linear in qd),
    ``accelerometers`` [m/s^2] (the specific force at the model's acceleration, linearised
    through gravity and the model's qdd) and ``marker`` (tip position [m]). Measurement
    variances come from the channels' noise and quantisation. Outputs: ``state`` [q; qd],
    ``covariance`` (2nq x 2nq, row-major) and ``q_std`` (nq): the standard deviations of q.
    State [x, P, tau, last sequences] lives in the Context.
    """

    def __init__(
        self,
        model: PccModel,
        sensors: SensorSuiteConfig,
        config: KalmanConfig = KalmanConfig(),
        initial_q: Optional[np.ndarray] = None,
    ) -> None:
        LeafSystem.__init__(self)
        require_instance("model", model, PccModel)
        require_instance("sensors", sensors, SensorSuiteConfig)
        require_instance("config", config, KalmanConfig)
        self.model, self.sensors, self.config = model, sensors, config
        self.channels = tuple(c for c in MEASUREMENTS if getattr(sensors, c).enabled)
        if not self.channels:
            raise ValueError(f"sensors must enable at least one of {MEASUREMENTS}")
        self.kinematics = kin = SensorKinematics(model)
        nq = model.nq
        self.nq, self.n, self.h = nq, 2 * nq, 1.0 / config.rate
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
                variance,
            )
        q0 = (
            model.rest_q.copy()
            if initial_q is None
            else model.check_coordinates("initial_q", initial_q)
        )
        P0 = np.diag(
            np.concatenate(
                [np.full(nq, config.initial_q_std**2), np.full(nq, config.initial_qd_std**2)]
            )
        )
        k = len(self.channels)
        # [x (2 nq), P (2 nq x 2 nq), tau of the last update (nq), last fused sequences (k)]
        x0 = np.concatenate([q0, np.zeros(nq), P0.ravel(), np.zeros(nq), np.zeros(k)])
        self.filter_state = self.DeclareDiscreteState(BasicVector(x0))
        self._scratch = DeclarePlantScratch(self, kin.plant)
        self.DeclarePeriodicDiscreteUpdateEvent(self.h, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)  # one update on demand
        n = self.n
        self.DeclareVectorOutputPort(
            "state", n, lambda c, o: o.SetFromVector(self._x(c)[:n]), {self.xd_ticket()}
        )
        self.DeclareVectorOutputPort(
            "covariance",
            n * n,
            lambda c, o: o.SetFromVector(self._x(c)[n : n + n * n]),
            {self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "q_std",
            nq,
            lambda c, o: o.SetFromVector(
                np.sqrt(np.diag(self._x(c)[n : n + n * n].reshape(n, n))[:nq])
            ),
            {self.xd_ticket()},
        )
        a = config.process_noise**2
        h = self.h
        self._Q = np.block(
            [
                [np.eye(nq) * a * h**4 / 4, np.eye(nq) * a * h**3 / 2],
                [np.eye(nq) * a * h**3 / 2, np.eye(nq) * a * h**2],
            ]
        )
        self._K, self._D = np.diag(model.stiffness), np.diag(model.damping)

    def _x(self, context):
        return context.get_discrete_state(self.filter_state).get_value()

    # ---------------------------------------------------------------- the model's step
    def _mass_and_bias(self, scratch, q, qd):
        """M(q) and C qd - tau_g (projected onto q)."""
        kin = self.kinematics
        M, coriolis, gravity = projected_dynamics(kin.plant, scratch.context, kin.P, kin.p0, q, qd)
        return M, coriolis - gravity

    def gravity_stiffness(self, scratch: PlantScratch, q: np.ndarray) -> np.ndarray:
        """-d tau_g / d q (nq x nq) by forward differences (nq + 1 gravity evaluations)."""
        kin, plant, ctx = self.kinematics, self.kinematics.plant, scratch.context
        nq, step = self.nq, 1e-7
        kin._set(scratch, q, np.zeros(nq))
        base = kin.P.T @ plant.CalcGravityGeneralizedForces(ctx)
        columns = []
        for i in range(nq):
            dq = np.zeros(nq)
            dq[i] = step
            kin._set(scratch, q + dq, np.zeros(nq))
            columns.append(-(kin.P.T @ plant.CalcGravityGeneralizedForces(ctx) - base) / step)
        return np.array(columns).T

    def predict(
        self,
        scratch: PlantScratch,
        x: np.ndarray,
        P: np.ndarray,
        tau: np.ndarray,
        gravity_stiffness: Optional[np.ndarray] = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x-, P-) one step ahead under ``tau`` (``gravity_stiffness``: -d tau_g / d q near x,
        computed when not given)."""
        nq, h, model = self.nq, self.h, self.model
        q, qd = x[:nq], x[nq:]
        M, bias = self._mass_and_bias(scratch, q, qd)
        A = M + h * self._D + h * h * self._K
        factor = _factor(A)
        qd_next = _solve(factor, M @ qd + h * (tau - bias - model.stiffness * (q - model.rest_q)))
        x_next = np.concatenate([q + h * qd_next, qd_next])
        if gravity_stiffness is None:
            gravity_stiffness = self.gravity_stiffness(scratch, q)
        dqd_dq = -h * _solve(factor, self._K + gravity_stiffness)
        dqd_dqd = _solve(factor, M)
        F = np.block([[np.eye(nq) + h * dqd_dq, h * dqd_dqd], [dqd_dq, dqd_dqd]])
        return x_next, F @ P @ F.T + self._Q

    # ---------------------------------------------------------------- measurements
    def measure(
        self,
        scratch: PlantScratch,
        channel: str,
        x: np.ndarray,
        acceleration: Optional[tuple] = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(predicted reading, its Jacobian d reading / d x) of ``channel`` at ``x``;
        ``acceleration`` (``acceleration()``'s) for the accelerometers."""
        nq, kin, model = self.nq, self.kinematics, self.model
        q, qd = x[:nq], x[nq:]
        zeros = np.zeros
        if channel == "encoders":
            T = model.tendon_map
            return model.tendon_lengths(q), np.hstack([T, zeros(T.shape)])
        if channel == "gyros":
            J = kin.gyro_jacobian(scratch, q)
            return J @ qd, np.hstack([zeros(J.shape), J])
        if channel == "accelerometers":
            qdd, dqdd_dq, dqdd_dqd = acceleration
            reading = kin.specific_forces(scratch, q, qd, qdd)
            # Gravity's part f = -R^T g turns with the segment: df/dq = [f]x J_B (J_B: the
            # gyros' Jacobian, the body-frame angular velocity per qd).
            J_B = kin.gyro_jacobian(scratch, q)
            f = kin.static_specific_forces(scratch, q).reshape(-1, 3)
            H_static = np.vstack(
                [_cross_matrix(fk) @ J_B[3 * k : 3 * k + 3] for k, fk in enumerate(f)]
            )
            J = kin.point_jacobian(scratch, q)  # the dynamic part, through the model's qdd
            return reading, np.hstack([H_static + J @ dqdd_dq, J @ dqdd_dqd])
        tip, J = kin.tip(scratch, q)
        return tip, np.hstack([J, zeros(J.shape)])

    @staticmethod
    def fuse(
        x: np.ndarray,
        P: np.ndarray,
        z: np.ndarray,
        predicted: np.ndarray,
        H: np.ndarray,
        variance: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x, P) after fusing reading z (Joseph form)."""
        R = np.eye(len(z)) * variance
        S = H @ P @ H.T + R
        gain = _solve(_factor(S), H @ P).T
        x = x + gain @ (z - predicted)
        I_KH = np.eye(len(x)) - gain @ H
        P = I_KH @ P @ I_KH.T + gain @ R @ gain.T
        return x, 0.5 * (P + P.T)

    def acceleration(
        self,
        scratch: PlantScratch,
        x: np.ndarray,
        tau: np.ndarray,
        gravity_stiffness: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(qdd, d qdd / d q, d qdd / d qd) of the model at ``x`` under ``tau`` (Coriolis
        derivatives neglected, as in ``predict``): what the accelerometers' reading assumes."""
        nq, model = self.nq, self.model
        q, qd = x[:nq], x[nq:]
        M, bias = self._mass_and_bias(scratch, q, qd)
        factor = _factor(M)
        net = tau - bias - model.stiffness * (q - model.rest_q) - model.damping * qd
        stiffness = self._K + gravity_stiffness
        return (
            _solve(factor, net),
            -_solve(factor, stiffness),
            -_solve(factor, self._D),
        )

    def _update(self, context, discrete_state):
        # The stored estimate is the prediction for the previous update's time, when the
        # readings now at the inputs were taken and the stored tau acted: fuse them there, then
        # predict to now under that tau (the plant's own step holds its input likewise).
        n, nq = self.n, self.nq
        s = self._x(context)
        x, P = s[:n], s[n : n + n * n].reshape(n, n)
        tau, last = s[n + n * n : n + n * n + nq], s[n + n * n + nq :].copy()
        scratch = plant_scratch(self._scratch, context)
        # Gravity's stiffness changes slowly: one evaluation serves the update.
        gravity_stiffness = self.gravity_stiffness(scratch, x[:nq])
        qdd = None
        for k, channel in enumerate(self.channels):
            port, sequence_port, variance = self._inputs[channel]
            sequence = sequence_port.Eval(context)[0]
            if sequence <= last[k]:
                continue
            z = port.Eval(context)
            if not np.all(np.isfinite(z)):
                continue  # a lost reading (a marker out of view): predict only
            if channel == "accelerometers":
                qdd = self.acceleration(scratch, x, tau, gravity_stiffness)
            predicted, H = self.measure(scratch, channel, x, qdd)
            x, P = self.fuse(x, P, z, predicted, H, variance)
            last[k] = sequence
        x, P = self.predict(scratch, x, P, tau, gravity_stiffness)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise RuntimeError(f"PccKalmanFilter diverged at t = {context.get_time():.4f} s")
        discrete_state.get_mutable_vector(self.filter_state).SetFromVector(
            np.concatenate([x, P.ravel(), self._tau.Eval(context), last])
        )


def _factor(A: np.ndarray) -> tuple:
    """Cholesky factor of the SPD matrix A (entries checked finite by the caller's result)."""
    return scipy.linalg.cho_factor(A, check_finite=False)


def _solve(factor: tuple, b: np.ndarray) -> np.ndarray:
    """A^-1 b from ``_factor(A)``."""
    return scipy.linalg.cho_solve(factor, b, check_finite=False)


def _cross_matrix(v: np.ndarray) -> np.ndarray:
    """[v]x: [v]x w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def normalised_error_squared(state: np.ndarray, truth: np.ndarray, covariance: np.ndarray) -> float:
    """NEES (x - x_true)^T P^-1 (x - x_true) of one estimate (chi-square with len(x) degrees
    of freedom when the filter is consistent)."""
    e = np.asarray(state, dtype=float) - np.asarray(truth, dtype=float)
    n = e.size
    P = np.asarray(covariance, dtype=float).reshape(n, n)
    return float(e @ _solve(_factor(P), e))


__all__ = [
    "MEASUREMENTS",
    "KalmanConfig",
    "PccKalmanFilter",
    "measurement_variance",
    "normalised_error_squared",
]
