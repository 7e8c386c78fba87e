"""The dynamic state estimator on a moving OctArm (docs/estimation.md): ``EstimationStudy``
(settings, YAML) and ``tracking_run`` / ``run_study`` (the filter against the simulated plant's
true state, with the plant's model and with a perturbed one)."""

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.sensing import (
    AddSensors,
    AddStateEstimator,
    KalmanConfig,
    SensorSuiteConfig,
    normalised_error_squared,
)
from continuum_drake.validation import require, require_bool, require_fields, require_time


def _no_pressures() -> SensorSuiteConfig:
    suite = SensorSuiteConfig()
    return replace(suite, pressures=replace(suite.pressures, enabled=False))


@dataclass
class EstimationStudy:
    """The OctArm (3 sections x 2 segments) swinging under sinusoidal joint torques on its u
    joints (``torque_amplitude`` [N m] at the base, falling linearly to 0.3 of it at the tip,
    at ``torque_frequency`` [rad/s]) for ``duration`` [s], sensed by ``sensors`` and estimated
    by a ``PccKalmanFilter`` with ``kalman``: once with the plant's model and once with its
    stiffness raised and its masses lowered by ``perturbation`` (a fraction)."""

    duration: float = 6.0
    torque_amplitude: float = 3.0
    torque_frequency: float = 2.0
    perturbation: float = 0.2
    sensors: SensorSuiteConfig = field(default_factory=_no_pressures)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    quick: bool = False

    def __post_init__(self):
        require_fields(self)
        require_time("duration", self.duration)
        require("torque_amplitude", self.torque_amplitude, lambda x: 0 <= x <= 1e3, "in [0, 1e3]")
        require("torque_frequency", self.torque_frequency, lambda x: 0 < x <= 1e3, "in (0, 1e3]")
        require("perturbation", self.perturbation, lambda x: 0 <= x < 1, "a fraction in [0, 1)")
        require_bool("quick", self.quick)

    @classmethod
    def quick_study(cls) -> "EstimationStudy":
        """A 1.5 s check run."""
        return cls(duration=1.5, quick=True)

    def perturbed_model(self) -> PccModel:
        """The estimator's wrong model: stiffness x (1 + p), mass x (1 - p)."""
        p = self.perturbation
        return PccModel(
            [
                replace(s, k_u=s.k_u * (1 + p), k_v=s.k_v * (1 + p), mass=s.mass * (1 - p))
                for s in OCTARM
            ]
        )


LOG_PERIOD = 0.02
"""Sampling of the compared estimates [s] (a multiple of the filter's and the plant's steps)."""

PLANT_STEP = 0.002
"""The plant's discrete step [s]."""


def tracking_run(study: EstimationStudy, estimator_model: PccModel) -> dict[str, np.ndarray]:
    """One run: {"times" [s], "truth" and "estimate" ((T, 2 nq) [q; qd]), "covariance"
    ((T, 2nq, 2nq))}, each estimate paired with the plant's state of its own time."""
    model = PccModel(OCTARM)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", PccPlant(model, time_step=PLANT_STEP))
    amplitude = np.tile([study.torque_amplitude, 0.0], model.nq // 2) * np.linspace(
        1, 0.3, model.nq
    )
    torque = builder.AddNamedSystem(
        "torque", Sine(amplitude, np.full(model.nq, study.torque_frequency), np.zeros(model.nq))
    )
    builder.Connect(torque.get_output_port(0), plant.GetInputPort("tau"))
    sensors = AddSensors(builder, plant, study.sensors)
    estimator = AddStateEstimator(
        builder, estimator_model, sensors, torque.get_output_port(0), study.kalman
    )
    truth = LogVectorOutput(plant.GetOutputPort("state"), builder, PLANT_STEP)
    estimate = LogVectorOutput(estimator.GetOutputPort("state"), builder, LOG_PERIOD)
    covariance = LogVectorOutput(estimator.GetOutputPort("covariance"), builder, LOG_PERIOD)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(study.duration)
    context = simulator.get_context()
    # A log at t sees the states before the updates at t: the filter's estimate for t - 1 /
    # rate (made at its update then) and the plant's state at t. Pair each estimate with the
    # plant's state of its own time.
    lag = int(round(1.0 / (study.kalman.rate * PLANT_STEP)))
    stride = int(round(LOG_PERIOD / PLANT_STEP))
    E = estimate.FindLog(context).data().T[1:]
    P = covariance.FindLog(context).data().T[1:]
    T = truth.FindLog(context).data().T[stride - lag :: stride][: len(E)]
    n = 2 * model.nq
    times = estimate.FindLog(context).sample_times()[1 : len(T) + 1] - 1.0 / study.kalman.rate
    return {
        "times": times,
        "truth": T,
        "estimate": E[: len(T)],
        "covariance": P[: len(T)].reshape(-1, n, n),
    }


def static_estimates(run: dict[str, np.ndarray], model: PccModel) -> np.ndarray:
    """(T, nq): the minimum-energy estimator of 3.3 (``CurvatureEstimator``, "joint", warm
    started at its previous answer) with ``model`` at each time of ``run``, given the true
    section bends (noise-free: its best case)."""
    from continuum_drake.estimator import CurvatureEstimator

    estimator = CurvatureEstimator(model, "joint")
    nq, q, out = model.nq, None, []
    for state in run["truth"]:
        q = estimator.estimate(model.section_bends(state[:nq]), warm_start=q)[0]
        out.append(q)
    return np.array(out)


def summarize_run(run: dict[str, np.ndarray], settle: float = 0.5) -> dict[str, Any]:
    """{rms_q_error_rad, rms_q_rad (the motion), max_q_error_rad, mean_nees, nees_dof,
    nees_within_95 (the share of times whose NEES lies inside the two-sided 95 % chi-square
    interval), normalised_q_error (per coordinate: RMS error over the filter's standard
    deviation), and with ``run["static"]`` static_rms_q_error_rad and static_over_dynamic (the
    static estimator's RMS error over the filter's)} after ``settle`` [s]."""
    import scipy.stats

    keep = run["times"] >= settle
    T, E, P = run["truth"][keep], run["estimate"][keep], run["covariance"][keep]
    nq = T.shape[1] // 2
    error = E[:, :nq] - T[:, :nq]
    std = np.sqrt(np.array([np.diag(p)[:nq] for p in P]))
    nees = np.array([normalised_error_squared(e, t, p) for e, t, p in zip(E, T, P)])
    low, high = scipy.stats.chi2.ppf([0.025, 0.975], 2 * nq)
    summary = {
        "rms_q_error_rad": float(np.sqrt((error**2).mean())),
        "max_q_error_rad": float(np.abs(error).max()),
        "rms_q_rad": float(np.sqrt((T[:, :nq] ** 2).mean())),
        "mean_nees": float(np.mean(nees)),
        "nees_dof": 2 * nq,
        "nees_within_95": float(((nees >= low) & (nees <= high)).mean()),
        "normalised_q_error": np.sqrt(((error / std) ** 2).mean(axis=0)).round(2).tolist(),
    }
    if "static" in run:
        static = np.sqrt(((run["static"][keep] - T[:, :nq]) ** 2).mean())
        summary["static_rms_q_error_rad"] = float(static)
        summary["static_over_dynamic"] = float(static / summary["rms_q_error_rad"])
    return summary


def run_study(study: EstimationStudy) -> tuple[dict[str, Any], dict[str, dict]]:
    """(summary {"plant_model": ..., "perturbed_model": ...} of ``summarize_run``, the runs),
    each run also estimated by the static estimator with the same model."""
    models = {"plant_model": PccModel(OCTARM), "perturbed_model": study.perturbed_model()}
    runs = {}
    for name, model in models.items():
        runs[name] = tracking_run(study, model)
        runs[name]["static"] = static_estimates(runs[name], model)
    return {name: summarize_run(run) for name, run in runs.items()}, runs


__all__ = ["EstimationStudy", "run_study", "summarize_run", "tracking_run"]
