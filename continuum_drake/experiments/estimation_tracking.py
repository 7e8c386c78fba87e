"""The dynamic state estimator on the moving OctArm of Table 3.2 (docs/estimation.md):
``EstimationStudy`` (settings, YAML) and ``tracking_run`` / ``run_study`` (the filter and the
static estimator of 3.3 against the simulated plant's true state, with the plant's model and
with models whose stiffness and mass are off by +-20 %)."""

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Optional

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from continuum_drake.data.run_recording import AddRunRecorder, closing_recorders
from continuum_drake.estimator import orientation_errors
from continuum_drake.experiments.pcc_steps import TABLE_3_2, experiment_model, experiment_torques
from continuum_drake.kinematics import allen_from_tendons
from continuum_drake.pcc import PccModel, PccPlant, scaled_model
from continuum_drake.sensing import (
    AddSensors,
    AddStateEstimator,
    KalmanConfig,
    PccKalmanFilter,
    SensorLog,
    SensorSuiteConfig,
    batch_smooth,
    normalised_error_squared,
)
from continuum_drake.validation import (
    require,
    require_bool,
    require_fields,
    require_int,
    require_time,
)


def _no_pressures() -> SensorSuiteConfig:
    suite = SensorSuiteConfig()
    return replace(suite, pressures=replace(suite.pressures, enabled=False))


MODELS = ("plant_model", "stiffer_lighter", "softer_heavier")
"""The estimators' models: the plant's, stiffness x (1 + p) and mass x (1 - p), and the
reverse (p: ``EstimationStudy.perturbation``)."""


@dataclass
class EstimationStudy:
    """The experiments ``experiments`` of Table 3.2 (numbers 1-7) on the hanging two-section
    OctArm of Table 3.1, their step at ``step_time`` [s], each run ``duration`` [s] after it,
    sensed by ``sensors`` (noisy: their defaults) and estimated by a ``PccKalmanFilter`` with
    ``kalman`` and by the static estimator of 3.3 (on the section bends of the noisy muscle
    lengths), each with the estimator models of ``MODELS``. The filter's ``tau`` is the
    experiment's torque (no pressures: the joints are driven directly). The runs of
    ``smoother_experiments`` are also estimated by ``batch_smooth`` over their first
    ``smoother_duration`` [s] (None: all of it), the accuracy reference."""

    experiments: list[int] = field(default_factory=lambda: [1, 2, 3, 4, 5, 6, 7])
    duration: float = 4.0
    step_time: float = 0.2
    perturbation: float = 0.2
    sensors: SensorSuiteConfig = field(default_factory=_no_pressures)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    smoother_experiments: list[int] = field(default_factory=lambda: [7])
    smoother_duration: Optional[float] = None
    quick: bool = False

    def __post_init__(self):
        require_fields(self)
        if not isinstance(self.experiments, (list, tuple)) or not self.experiments:
            raise ValueError(
                f"experiments must be a list of Table 3.2 numbers, got {self.experiments!r}"
            )
        for number in self.experiments:
            require_int("experiments", number, 1, 7)
        if not isinstance(self.smoother_experiments, (list, tuple)):
            raise ValueError(
                f"smoother_experiments must be a list of Table 3.2 numbers, got "
                f"{self.smoother_experiments!r}"
            )
        for number in self.smoother_experiments:
            require_int("smoother_experiments", number, 1, 7)
        if self.smoother_duration is not None:
            require_time("smoother_duration", self.smoother_duration)
            require(
                "smoother_duration",
                self.smoother_duration,
                lambda d: d > SETTLE,
                f"longer than the {SETTLE:g} s the summaries skip",
            )
        require_time("duration", self.duration)
        require_time("step_time", self.step_time, zero=True)
        require("perturbation", self.perturbation, lambda x: 0 <= x < 1, "a fraction in [0, 1)")
        require_bool("quick", self.quick)

    @classmethod
    def quick_study(cls) -> "EstimationStudy":
        """Experiment 7 for 1.5 s, smoothed over its first 0.8 s: a check run."""
        return cls(experiments=[7], duration=1.5, smoother_duration=0.8, quick=True)

    def models(self) -> dict[str, PccModel]:
        """{name in ``MODELS``: the estimators' model}."""
        p, plant = self.perturbation, experiment_model()
        return {
            "plant_model": plant,
            "stiffer_lighter": scaled_model(plant, mass=1 - p, stiffness=1 + p),
            "softer_heavier": scaled_model(plant, mass=1 + p, stiffness=1 - p),
        }


SETTLE = 0.5
"""The summaries' settling time: errors count from this time on [s]."""

LOG_PERIOD = 0.02
"""Sampling of the compared estimates [s] (a multiple of the filter's and the plant's steps)."""

PLANT_STEP = 0.002
"""The plant's discrete step [s]."""


def tracking_run(
    study: EstimationStudy, number: int, estimator_model: PccModel, sensor_log: bool = False
) -> dict[str, np.ndarray]:
    """One run of experiment ``number``: {"times" [s], "truth" and "estimate" ((T, 2 nq)
    [q; qd]), "covariance" ((T, 2nq, 2nq)), "encoders" ((T, 3 N) the measured muscle lengths
    [m])}, each paired with the plant's state of its own time. With ``sensor_log`` also
    "sensor_log" (``SensorLog``: tau and the readings new at every filter update),
    "filter_x" ((N, 3 nq) the filter's [q; qd; f] at those updates) and "filter_truth"
    ((N, 2 nq) the plant's state then)."""
    model = experiment_model()
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", PccPlant(model, time_step=PLANT_STEP))
    torque = builder.AddNamedSystem(
        "torque", experiment_torques(model, TABLE_3_2[number - 1], study.step_time)
    )
    builder.Connect(torque.get_output_port(0), plant.GetInputPort("tau"))
    sensors = AddSensors(builder, plant, study.sensors)
    estimator = AddStateEstimator(
        builder, estimator_model, sensors, torque.get_output_port(0), study.kalman
    )
    truth = LogVectorOutput(plant.GetOutputPort("state"), builder, PLANT_STEP)
    logs = {
        "estimate": LogVectorOutput(estimator.GetOutputPort("state"), builder, LOG_PERIOD),
        "covariance": LogVectorOutput(estimator.GetOutputPort("covariance"), builder, LOG_PERIOD),
        "encoders": LogVectorOutput(sensors.measurement("encoders"), builder, LOG_PERIOD),
    }
    h = 1.0 / study.kalman.rate
    if sensor_log and abs(h / PLANT_STEP - round(h / PLANT_STEP)) > 1e-9:
        raise ValueError(
            f"kalman.rate ({study.kalman.rate:g} Hz) must make the filter's period a multiple of "
            f"the plant's {PLANT_STEP:g} s step to pair its updates with the true state"
        )
    if sensor_log:
        fine = {
            "tau": LogVectorOutput(torque.get_output_port(0), builder, h),
            "state": LogVectorOutput(estimator.GetOutputPort("state"), builder, h),
            "force": LogVectorOutput(estimator.GetOutputPort("external_force"), builder, h),
        }
        for channel in estimator.channels:
            measurement, sequence = sensors.ports[channel]
            fine[channel] = LogVectorOutput(measurement, builder, h)
            fine[f"{channel}_sequence"] = LogVectorOutput(sequence, builder, h)
    AddRunRecorder(  # inside data.run_recording.recording_runs (a script's --bag)
        builder,
        f"estimation_experiment{number}",
        model,
        plant.GetOutputPort("state"),
        {"estimated_state": estimator.GetOutputPort("state"), "tau": torque.get_output_port(0)},
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    with closing_recorders(diagram):
        simulator.AdvanceTo(study.step_time + study.duration)
    context = simulator.get_context()
    # A log at t sees the states before the updates at t: the plant's state at t, the readings
    # taken at t and the filter's estimate fused from them.
    stride = int(round(LOG_PERIOD / PLANT_STEP))
    data = {name: log.FindLog(context).data().T[1:] for name, log in logs.items()}
    T = truth.FindLog(context).data().T[stride::stride][: len(data["estimate"])]
    n = 2 * model.nq
    times = logs["estimate"].FindLog(context).sample_times()[1 : len(T) + 1]
    run = {name: values[: len(T)] for name, values in data.items()}
    run["covariance"] = run["covariance"].reshape(-1, n, n)
    run.update(times=times, truth=T)
    if sensor_log:
        run.update(_sensor_log(fine, context, estimator.channels, truth, h))
    return run


def _sensor_log(fine, context, channels, truth, h) -> dict[str, Any]:
    """The filter-rate logs of ``tracking_run`` as a ``SensorLog`` and its companions."""
    data = {name: log.FindLog(context).data().T for name, log in fine.items()}
    times = fine["tau"].FindLog(context).sample_times()
    truth_log = truth.FindLog(context)
    stride = int(round(h / PLANT_STEP))
    N = min(len(times), len(truth_log.sample_times()[::stride]))
    readings = {}
    for channel in channels:
        values = data[channel][:N].copy()
        sequence = data[f"{channel}_sequence"][:N, 0]
        fresh = np.diff(sequence, prepend=0.0) > 0
        values[~fresh] = np.nan
        readings[channel] = values
    return {
        "sensor_log": SensorLog(times[:N], data["tau"][:N], readings),
        "filter_x": np.hstack([data["state"][:N], data["force"][:N]]),
        "filter_truth": truth_log.data().T[::stride][:N],
    }


def measured_bends(model: PccModel, muscle_lengths: np.ndarray) -> np.ndarray:
    """(N, 2) section bends (u, v) [rad] of measured muscle lengths [m] (Table 2.1)."""
    return np.array(
        [
            allen_from_tendons(muscle_lengths[3 * i : 3 * i + 3], s.d)[:2]
            for i, s in enumerate(model.sections)
        ]
    )


def static_estimates(run: dict[str, np.ndarray], model: PccModel) -> np.ndarray:
    """(T, nq): the minimum-energy estimator of 3.3 (``CurvatureEstimator``, "joint", warm
    started at its previous answer) with ``model`` at each time of ``run``, from the section
    bends of its measured muscle lengths."""
    from continuum_drake.estimator import CurvatureEstimator

    estimator = CurvatureEstimator(model, "joint")
    q, out = None, []
    for lengths in run["encoders"]:
        q = estimator.estimate(measured_bends(model, lengths), warm_start=q)[0]
        out.append(q)
    return np.array(out)


def rms_orientation_error(model: PccModel, estimates: np.ndarray, truth: np.ndarray) -> float:
    """RMS over times and IMU places of ``orientation_errors`` [rad]: each section's midpoint
    and tip orientation relative to its base, what 3.3.2's IMUs compare."""
    nq = model.nq
    errors = [orientation_errors(model, e[:nq], t[:nq]) for e, t in zip(estimates, truth)]
    return float(np.sqrt(np.mean(np.square(errors))))


def summarize_run(
    run: dict[str, np.ndarray], model: PccModel, settle: float = SETTLE
) -> dict[str, Any]:
    """{rms_q_error_rad, rms_q_rad (the motion), max_q_error_rad, rms_orientation_error_rad,
    mean_nees, nees_dof, nees_within_95 (the share of times whose NEES lies inside the two-sided
    95 % chi-square interval), normalised_q_error (per coordinate: RMS error over the filter's
    standard deviation), and with ``run["static"]`` static_rms_orientation_error_rad and
    static_over_dynamic (the static estimator's RMS orientation error over the filter's)} after
    ``settle`` [s]."""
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
        "rms_orientation_error_rad": rms_orientation_error(model, E, T),
        "mean_nees": float(np.mean(nees)),
        "nees_dof": 2 * nq,
        "nees_within_95": float(((nees >= low) & (nees <= high)).mean()),
        "normalised_q_error": np.sqrt(((error / std) ** 2).mean(axis=0)).round(2).tolist(),
    }
    if "static" in run:
        static = rms_orientation_error(model, run["static"][keep], T)
        summary["static_rms_orientation_error_rad"] = static
        summary["static_over_dynamic"] = static / summary["rms_orientation_error_rad"]
    return summary


def smooth_run(
    study: EstimationStudy, run: dict[str, Any], model: PccModel, settle: float = SETTLE
) -> dict[str, Any]:
    """``batch_smooth`` over the first ``study.smoother_duration`` of a ``tracking_run`` with
    ``sensor_log``, from the filter's trajectory, with the filter's ``model``; stores
    run["smoother_x"] and run["smoother_times"] and returns {filter_ and
    smoother_rms_orientation_error_rad, filter_ and smoother_rms_q_error_rad,
    filter_over_smoother, cost, initial_cost, residuals, unknowns, exact_steps} after
    ``settle`` [s], both on the filter's updates."""
    log = run["sensor_log"]
    N = len(log.times)
    if study.smoother_duration is not None:
        N = min(N, int(round(study.smoother_duration * study.kalman.rate)) + 1)
    window = SensorLog(log.times[:N], log.tau[:N], {c: v[:N] for c, v in log.readings.items()})
    kalman = PccKalmanFilter(model, study.sensors, study.kalman)
    result = batch_smooth(kalman, window, initial_guess=run["filter_x"][:N])
    run["smoother_x"], run["smoother_times"] = result.x, window.times
    plant = experiment_model()
    nq = plant.nq
    keep = window.times >= settle
    if not keep.any():
        raise ValueError(f"smoother_duration must reach past the settling time {settle:g} s")
    truth = run["filter_truth"][:N][keep]
    filtered, smoothed = run["filter_x"][:N][keep], result.x[keep]
    errors = {
        name: rms_orientation_error(plant, x, truth)
        for name, x in (("filter", filtered), ("smoother", smoothed))
    }
    return {
        "filter_rms_orientation_error_rad": errors["filter"],
        "smoother_rms_orientation_error_rad": errors["smoother"],
        "filter_over_smoother": errors["filter"] / errors["smoother"],
        "filter_rms_q_error_rad": float(np.sqrt(np.mean((filtered[:, :nq] - truth[:, :nq]) ** 2))),
        "smoother_rms_q_error_rad": float(
            np.sqrt(np.mean((smoothed[:, :nq] - truth[:, :nq]) ** 2))
        ),
        "cost": result.cost,
        "initial_cost": result.initial_cost,
        "residuals": result.residuals,
        "unknowns": int(result.x.size),
        "exact_steps": result.exact_steps,
        "duration_s": float(window.times[-1] - window.times[0]),
    }


def run_study(
    study: EstimationStudy, progress: Optional[Callable[[str], Any]] = print
) -> tuple[dict[str, dict[str, Any]], dict[str, dict]]:
    """(summary {"exp<k>": {model name: ``summarize_run``}}, the runs by the same keys), each
    run also estimated by the static estimator with the same model."""
    summary, runs = {}, {}
    models = study.models()
    for number in study.experiments:
        slug = f"exp{number}"
        summary[slug], runs[slug] = {}, {}
        for name, model in models.items():
            if progress:
                progress(f"estimation: experiment {number}, {name} ...")
            smoothed = number in study.smoother_experiments
            run = tracking_run(study, number, model, sensor_log=smoothed)
            run["static"] = static_estimates(run, model)
            runs[slug][name] = run
            summary[slug][name] = summarize_run(run, models["plant_model"])
            if smoothed:
                if progress:
                    progress(f"estimation: experiment {number}, {name}: batch smoother ...")
                summary[slug][name]["smoother"] = smooth_run(study, run, model)
    return summary, runs


__all__ = [
    "MODELS",
    "EstimationStudy",
    "measured_bends",
    "rms_orientation_error",
    "run_study",
    "smooth_run",
    "static_estimates",
    "summarize_run",
    "tracking_run",
]
