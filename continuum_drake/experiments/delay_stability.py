"""Delay and stability of the direct force-reflecting loop (2.4, 5.1.1), the wave channel that
stays passive at any constant delay, and the passive wall stiffness (Colgate and Schenkel),
on ``continuum_drake.analysis``. ``DelayStabilityStudy`` holds the study's sizes; ``run_study``
computes every number of ``diagrams/delay_stability.py``'s results.json."""

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Optional, Union

import numpy as np

from continuum_drake.analysis import (
    SEEDED_BLOCKS,
    SHARED_BLOCKS,
    analysis_config,
    critical_value,
    delay_stability_map,
    diagram_jacobian,
    jacobian_mismatch,
    linear_jacobian,
    linearize_teleoperation,
    validate_point,
)
from continuum_drake.experiments.teleoperation import (
    DISTAL,
    experiment_config,
    master_earlier,
    run_config,
    run_teleoperation,
)
from continuum_drake.haptoct import DeviceDynamics
from continuum_drake.network import DEFAULT_LINK_RATE, LinkParams, WaveParams
from continuum_drake.params import HAPTIC_RATE
from continuum_drake.teleop import TeleopConfig
from continuum_drake.validation import (
    require,
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
)

if TYPE_CHECKING:
    from continuum_drake.executors import DaskExecutor, InProcessExecutor, ProcessExecutor


@dataclass
class WaveCase:
    """Experiment 3 over the wave channel at one constant ``delay`` [s] plus ``jitter`` [s]."""

    label: str = "0.1 s"
    delay: float = 0.1
    jitter: float = 0.0

    def __post_init__(self):
        require_fields(self)
        require_positive("delay", self.delay)
        require_nonnegative("jitter", self.jitter)


@dataclass
class ValidationPoint:
    """A linear-vs-nonlinear check: ``C_e`` [N/m] at ``delay`` [s], master perturbed by
    ``amplitude`` [rad] (amplitude / 10 [m] on s), growth measured over [start, stop] [s]."""

    label: str = "clearly stable"
    delay: float = 0.1
    C_e: float = 300.0
    amplitude: float = 0.02
    start: float = 1.0
    stop: float = 3.0

    def __post_init__(self):
        require_fields(self)
        require_nonnegative("delay", self.delay)
        require_positive("C_e", self.C_e)
        require_positive("amplitude", self.amplitude)
        require_nonnegative("start", self.start)
        require("stop", self.stop, lambda x: x > self.start >= 0, f"> start ({self.start}) >= 0")


def _wave_cases():
    return [
        WaveCase("0.1 s", 0.1),
        WaveCase("0.5 s", 0.5),
        WaveCase("2 s", 2.0),
        WaveCase("0.5 s + 50 ms jitter", 0.5, 0.05),
    ]


def _validation_points():
    return [
        ValidationPoint("clearly stable", 0.1, 300.0, 0.02, 1.0, 3.0),
        ValidationPoint("near critical", 0.1, 470.0, 0.01, 1.0, 5.0),
        ValidationPoint("clearly unstable", 0.1, 800.0, 0.0005, 0.5, 2.5),
    ]


@dataclass
class DelayStabilityStudy:
    """The study's grids and checks (defaults: the full run)."""

    grid_points: int = 13
    """Points per axis of the two stability maps."""
    max_delay: float = 0.3
    """Largest one-way delay of the delay x C_e map [s]."""
    min_C_e: float = 100.0
    max_C_e: float = 3000.0
    """C_e range [N/m] (log-spaced)."""
    max_C_de: float = 40.0
    """Largest C_de of the C_e x C_de map [N s/m]."""
    fine_points: int = 60
    """C_e points of the fine sweep at 0.1 s that finds the largest stable C_e."""
    autodiff_C_e: float = 467.0
    autodiff_ticks: int = 960
    """The AutoDiffXd check: gain [N/m] and haptic ticks (960: two hyperperiods)."""
    validation: list[ValidationPoint] = field(default_factory=_validation_points)
    wave_cases: list[WaveCase] = field(default_factory=_wave_cases)
    quick: bool = False
    """A short check run: coarse grids, no validation and wave runs; no verdict in the report."""

    def __post_init__(self):
        require_fields(self)
        require_int("grid_points", self.grid_points, 2)
        require_int("fine_points", self.fine_points, 2)
        require_int("autodiff_ticks", self.autodiff_ticks, 1)
        for name in ("max_delay", "min_C_e", "max_C_de", "autodiff_C_e"):
            require_positive(name, getattr(self, name))
        require("max_C_e", self.max_C_e, lambda x: x > self.min_C_e, f"> min_C_e ({self.min_C_e})")

    @classmethod
    def quick_study(cls) -> "DelayStabilityStudy":
        """Coarse grids, no validation and wave runs."""
        return cls(grid_points=5, fine_points=25, validation=[], wave_cases=[], quick=True)

    def delays(self) -> np.ndarray:
        return np.linspace(0.0, self.max_delay, self.grid_points)

    def gains(self, points: Optional[int] = None) -> np.ndarray:
        return np.geomspace(
            self.min_C_e, self.max_C_e, self.grid_points if points is None else points
        )

    def rates(self) -> np.ndarray:
        return np.linspace(0.0, self.max_C_de, self.grid_points)


def stability_map(
    rows: Sequence[float],
    gains: Sequence[float],
    config_for: Callable[[float, float], TeleopConfig],
    progress: Optional[Callable[[int, int], Any]] = None,
    executor: Optional[Union["InProcessExecutor", "ProcessExecutor", "DaskExecutor"]] = None,
) -> np.ndarray:
    """rho (len(rows), len(gains)) of ``config_for(row, gain)``, the points run on
    ``executor`` (``continuum_drake.executors``; default in-process), ``progress(done, total)``
    as points finish."""
    return delay_stability_map(config_for, rows, gains, executor=executor, progress=progress)[0]


def passive_wall_stiffness() -> dict[str, float]:
    """Largest passive wall stiffness per cable [N/m] rendered at the haptic rate and over the
    link (Colgate and Schenkel: passive iff b > K T / 2 + B, so K_max = 2 (b - B) / T, B = 0;
    b the device's axial damping shared by a section's 3 cables)."""
    b_axial = DeviceDynamics().axial_damping / 3
    return {
        "local_2500Hz_N_per_m": 2 * b_axial * HAPTIC_RATE,
        "over_link_26Hz_N_per_m": 2 * b_axial * DEFAULT_LINK_RATE,
    }


def max_length_forces(C_e: float, delay: float = 0.1) -> dict[str, dict[str, Any]]:
    """Experiment 1 (2.2.9.1) with the slave in the loop at gain C_e and the given one-way delay:
    the distal cables' force at the end [N], with the 13 cm virtual limit (as run in 2.2.9.1)
    and without it (the slave-error force C_e e alone)."""
    out = {}
    base = experiment_config("max_length", delay, with_slave=True)
    for label, l_max in (
        ("with_13cm_limit", base.impedance.l_max),
        ("slave_error_only", [0.2, 0.2, 0.2]),
    ):
        summary = run_config(
            replace(base, impedance=replace(base.impedance, C_e=C_e, l_max=list(l_max)))
        ).summary
        out[label] = {
            "final_distal_forces_N": summary["final_distal_forces_N"],
            "max_cable_force_N": summary["max_cable_force_N"],
        }
    return out


def autodiff_check(
    delay: float = 0.1, C_e: float = 467.0, ticks: int = 960
) -> tuple[dict[str, Any], np.ndarray]:
    """The assembled linear model against the AutoDiffXd Jacobian of the whole diagram over
    ``ticks`` haptic periods. Returns (numbers, grid): grid[r][c] the relative mismatch of
    state block ``SHARED_BLOCKS[r]`` after the ticks with respect to ``SEEDED_BLOCKS[c]``."""
    config = analysis_config(delay, C_e=C_e)
    started = time.perf_counter()
    J, rows, columns = diagram_jacobian(config, ticks)
    seconds = time.perf_counter() - started
    mismatch = jacobian_mismatch(
        J, linear_jacobian(linearize_teleoperation(config), ticks), rows, columns
    )
    worst = max(mismatch, key=mismatch.get)
    grid = np.array([[mismatch[(r, c)] for c in SEEDED_BLOCKS] for r in SHARED_BLOCKS])
    return (
        {
            "one_way_delay_s": delay,
            "C_e": C_e,
            "ticks": ticks,
            "max_relative_mismatch": max(mismatch.values()),
            "worst_block_pair": list(worst),
            "jacobian_shape": list(J.shape),
            "autodiff_seconds": seconds,
        },
        grid,
    )


def validation_checks(
    points: Sequence[ValidationPoint], progress: Optional[Callable[[int, int], Any]] = None
) -> tuple[list[dict[str, Any]], list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """``validate_point`` at each ``ValidationPoint``. Returns (checks, traces): the numbers, and
    per point (times, nonlinear deviation, linear deviation) for plotting."""
    checks, traces = [], []
    for k, p in enumerate(points):
        r = validate_point(
            analysis_config(p.delay, C_e=p.C_e, duration=p.stop + 0.5),
            np.tile([p.amplitude, p.amplitude, p.amplitude / 10], 3),
            p.start,
            p.stop,
        )
        checks.append(
            {
                "label": p.label,
                "delay_s": p.delay,
                "C_e": p.C_e,
                "window_s": [p.start, p.stop],
                **{
                    key: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v))
                    for key, v in r.items()
                    if not isinstance(v, np.ndarray)
                },
            }
        )
        traces.append((r["times"], r["deviation_nonlinear"], r["deviation_linear"]))
        if progress is not None:
            progress(k + 1, len(points))
    return checks, traces


def wave_channel_cases(
    cases: Sequence[WaveCase], progress: Optional[Callable[[int, int], Any]] = None
) -> tuple[list[dict[str, Any]], list[tuple[np.ndarray, np.ndarray]]]:
    """Experiment 3 over the wave channel per ``WaveCase``: stability, observed energy and the
    costs (felt mass b T, felt stiffness b / T, position drift). Returns (numbers, traces):
    traces per case (times [s], observed energy [J])."""
    b = WaveParams().b
    numbers, traces = [], []
    for k, case in enumerate(cases):
        result = run_teleoperation(
            "unknown_obstacle",
            one_way_delay=case.delay,
            channel="wave",
            master_to_slave=LinkParams(delay=case.delay, jitter=case.jitter, seed=0),
            slave_to_master=LinkParams(delay=case.delay, jitter=case.jitter, seed=1),
        )
        s, t = result.signals, result.times
        master_then = master_earlier(
            result, case.delay
        )  # what the slave is commanded to follow now
        late = t > t[-1] - 8.0
        drift = np.abs(
            s["slave_command"][late, 3 * DISTAL : 3 * DISTAL + 2]
            - master_then[late, 3 * DISTAL : 3 * DISTAL + 2]
        ).mean()
        bend = np.abs(s["slave_section_bends"][:, 3 * DISTAL : 3 * DISTAL + 2]).max()
        numbers.append(
            {
                "label": case.label,
                "delay_s": case.delay,
                "jitter_s": case.jitter,
                "stable": bool(result.summary["finite"] and bend < 1.0),
                "max_slave_bend_rad": float(bend),
                "min_observed_energy_J": float(s["observed_energy"].min()),
                "felt_mass_kg": b * case.delay,
                "felt_stiffness_N_per_m": b / case.delay,
                "position_drift_rad": float(drift),
                "obstacle_direction_error_deg": result.summary.get(
                    "obstacle_direction_error_deg", float("nan")
                ),
                "contact_force_fraction": result.summary.get(
                    "contact_force_fraction", float("nan")
                ),
                "real_time_factor": result.real_time_factor,
            }
        )
        traces.append((t, s["observed_energy"][:, 0]))
        if progress is not None:
            progress(k + 1, len(cases))
    return numbers, traces


def run_study(
    study: DelayStabilityStudy,
    progress: Optional[Callable[[str, int, int], Any]] = None,
    executor: Optional[Union["InProcessExecutor", "ProcessExecutor", "DaskExecutor"]] = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Every number of the study, its stability maps on ``executor`` (default in-process).
    ``progress(stage, done, total)``. Returns (results, plots): results is JSON-able; plots holds
    the arrays and traces the figures need."""
    report = (
        (lambda stage: lambda done, total: progress(stage, done, total))
        if progress
        else (lambda stage: None)
    )
    start = time.perf_counter()
    delays, gains, rates = study.delays(), study.gains(), study.rates()
    rho_delay = stability_map(
        delays, gains, lambda d, g: analysis_config(d, C_e=g), report("delay x C_e map"), executor
    )
    rho_rate = stability_map(
        rates,
        gains,
        lambda cde, g: analysis_config(0.1, C_e=g, C_de=cde),
        report("C_e x C_de map at 0.1 s"),
        executor,
    )
    critical_delay = [critical_value(delays, rho_delay[:, j]) for j in range(len(gains))]
    fine = study.gains(study.fine_points)
    rho_fine = delay_stability_map(
        lambda d, g: analysis_config(d, C_e=g), [0.1], fine, executor=executor
    )[0][0]
    largest = critical_value(fine, rho_fine)
    results = {
        "delays_s": delays.tolist(),
        "C_e_N_per_m": gains.tolist(),
        "rho_delay_Ce": rho_delay.tolist(),
        "C_de_N_s_per_m": rates.tolist(),
        "rho_Ce_Cde": rho_rate.tolist(),
        "critical_delay_s": critical_delay,
        "largest_stable_C_e_at_0.1s": largest,
        "error_force_for_9mm_at_that_C_e_N": None if largest is None else largest * 0.009,
        "max_length_at_that_C_e": None if largest is None else max_length_forces(largest),
        "passive_wall_stiffness": passive_wall_stiffness(),
    }
    results["autodiff_check"], mismatch = autodiff_check(
        0.1, study.autodiff_C_e, study.autodiff_ticks
    )
    plots = {
        "delays": delays,
        "gains": gains,
        "rates": rates,
        "rho_delay": rho_delay,
        "rho_rate": rho_rate,
        "critical_delay": critical_delay,
        "mismatch": mismatch,
    }
    if study.validation:
        results["validation"], plots["validation"] = validation_checks(
            study.validation, report("validation")
        )
    if study.wave_cases:
        results["wave"], plots["wave"] = wave_channel_cases(
            study.wave_cases, report("wave channel")
        )
    results["wall_time_s"] = time.perf_counter() - start
    return results, plots
