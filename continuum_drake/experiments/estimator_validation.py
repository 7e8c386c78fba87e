"""Validation of the minimum-energy curvature estimator (Ch. 3.3, after Figs. 3.6-3.7).

The simulated hanging OctArm of Table 3.1 is the ground truth (the dissertation used three IMUs
per section). Each static case drives the PCC plant with constant joint torques to static
equilibrium, feeds its section bends to both estimators (``estimator.METHODS``) and compares the
mid-point and tip orientation of every section (relative to the section's base). A dynamic case
runs experiment 7 of Table 3.2 and estimates along the motion. ``EstimatorValidation`` holds the
settings, ``run_estimator_validation`` runs them.
"""

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np
from numpy.typing import ArrayLike

from continuum_drake.estimator import METHODS, CurvatureEstimator, orientation_errors
from continuum_drake.experiments.pcc_steps import (
    STEP_TIME,
    TABLE_3_2,
    StepTorques,
    build_experiment_diagram,
    experiment_model,
    run_experiment,
    simulate,
)
from continuum_drake.pcc import PccModel
from continuum_drake.validation import (
    TIME_RANGE,
    require,
    require_fields,
    require_instance,
    require_int,
    require_positive,
    require_time,
    require_vector,
    validate_config,
)

JOINTS = 8
"""Joints of the two-section, two-segments-per-section model: [u1, v1, u2, v2, u3, v3, u4, v4]."""

EQUILIBRIUM_TOLERANCE = 1e-6
"""Largest static residual |E + G - tau| [N m] accepted as equilibrium."""

DYNAMIC_CASE = "experiment 7 (during motion)"


@dataclass
class StaticCase:
    """A static case: constant ``torques`` [N m] on [u1, v1, u2, v2, u3, v3, u4, v4]."""

    category: str = "equal torque (planar)"
    name: str = "no torque"
    torques: list[float] = field(default_factory=lambda: [0.0] * JOINTS)

    def __post_init__(self):
        require_fields(self)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"case name must be a non-empty string, got {self.name!r}")
        require_vector(f"case {self.name!r} torques", self.torques, JOINTS)


def _cases(*rows):
    return [StaticCase(category, name, [float(t) for t in tau]) for category, name, tau in rows]


def default_cases() -> list[StaticCase]:
    """Equal torques (planar: the estimator's assumption), under-actuated S shapes, spatial
    bends."""
    return _cases(
        ("equal torque (planar)", "proximal v 1", [0, 1, 0, 1, 0, 0, 0, 0]),
        ("equal torque (planar)", "distal u 1", [0, 0, 0, 0, 1, 0, 1, 0]),
        ("equal torque (planar)", "both v 1", [0, 1, 0, 1, 0, 1, 0, 1]),
        ("equal torque (planar)", "S: proximal -2, distal +1 (u)", [-2, 0, -2, 0, 1, 0, 1, 0]),
        ("equal torque (planar)", "both v 1.5", [0, 1.5, 0, 1.5, 0, 1.5, 0, 1.5]),
        ("under-actuated S", "proximal v +1.5 / -1.0", [0, 1.5, 0, -1.0, 0, 0, 0, 0]),
        ("under-actuated S", "distal u +1.0 / -1.5", [0, 0, 0, 0, 1.0, 0, -1.5, 0]),
        ("under-actuated S", "both sections S", [0, 1.2, 0, -0.8, 0, -0.6, 0, 0.9]),
        ("spatial", "orthogonal planes (exp 6)", [0, 1, 0, 1, 1, 0, 1, 0]),
        ("spatial", "oblique proximal", [0.7, 0.7, 0.7, 0.7, 0, 0, 0, 0]),
        ("spatial", "oblique both", [0.7, 0.7, 0.7, 0.7, -0.5, 0.9, -0.5, 0.9]),
        ("spatial", "twisted S", [0, 1.2, 0.6, -0.8, 0.8, 0, -0.4, 0.9]),
    )


def quick_cases() -> list[StaticCase]:
    """One case of each category."""
    cases = default_cases()
    return [cases[2], cases[5], cases[9]]


@dataclass
class EstimatorValidation:
    """The validation of ``diagrams/estimator_validation.py`` (defaults: the full run)."""

    cases: list[StaticCase] = field(default_factory=default_cases)
    settle: float = 15.0
    """Simulated time [s] after the torque step (at 5 s) before a static case is read."""
    dynamic_duration: float = 20.0
    """Simulated time [s] of experiment 7 (the step is at 5 s)."""
    dynamic_sample_period: float = 0.05
    """Period [s] at which experiment 7's state is estimated."""
    timing_repeats: int = 20
    """Estimates per case timed for the mean estimate time."""
    quick: bool = False
    """A short check run: results are marked quick and get no verdict in the report."""

    def __post_init__(self):
        require_fields(self)
        if len(self.cases) == 0:
            raise ValueError("cases must list at least one static case")
        for case in self.cases:
            require_instance("cases[...]", case, StaticCase)
        names = [case.name for case in self.cases]
        if len(set(names)) != len(names):
            raise ValueError(f"case names must be unique, got {names}")
        require_positive("settle", self.settle)
        require(
            "dynamic_duration",
            self.dynamic_duration,
            lambda x: STEP_TIME < x <= TIME_RANGE[1],
            f"a time in ({STEP_TIME}, {TIME_RANGE[1]:g}] s (after the step time)",
        )
        require_time("dynamic_sample_period", self.dynamic_sample_period)
        require_int("timing_repeats", self.timing_repeats, 1)

    @classmethod
    def quick_study(cls) -> "EstimatorValidation":
        """Three static cases (one per category) and a 9 s experiment 7."""
        return cls(cases=quick_cases(), dynamic_duration=9.0, quick=True)


def equilibrium(
    model: PccModel,
    tau: ArrayLike,
    settle: float = 15.0,
    progress: Optional[Callable[[float, float], Any]] = None,
) -> np.ndarray:
    """Static equilibrium of the plant under tau [N m], stepped on at STEP_TIME and held for
    settle [s]."""
    diagram, logger = build_experiment_diagram(model, StepTorques(np.asarray(tau, dtype=float)))
    _, x, _ = simulate(
        diagram, logger, STEP_TIME + settle, progress=progress, recorded_as=("equilibrium", model)
    )
    q = x[-1, : model.nq]
    residual = np.abs(model.static_residual(q, tau)).max()
    if residual > EQUILIBRIUM_TOLERANCE:
        raise RuntimeError(
            f"not at equilibrium {settle} s after the step (residual {residual:.2e} N m)"
        )
    return q


def time_estimate(
    estimator: CurvatureEstimator, bends: np.ndarray, repeats: int = 20
) -> tuple[np.ndarray, dict[str, Any], float]:
    """(q, info, mean seconds per estimate) over ``repeats`` estimates (after one warm-up)."""
    estimator.estimate(bends)
    start = time.perf_counter()
    for _ in range(repeats):
        q, info = estimator.estimate(bends)
    return q, info, (time.perf_counter() - start) / repeats


@dataclass
class EstimatorValidationRun:
    """What ``run_estimator_validation`` returns: ``rows`` (errors.csv's rows: one per static case,
    method and section, then one per method for the dynamic case), and experiment 7's ``times`` [s]
    with each method's worst orientation error [rad] at those times (``dynamic``)."""

    settings: EstimatorValidation
    rows: list
    times: np.ndarray
    dynamic: dict

    @property
    def static_case_names(self) -> list[str]:
        return [case.name for case in self.settings.cases]

    def worst_error(self, case: str, method: str) -> float:
        """The worst mid/tip orientation error [rad] of a case (or ``DYNAMIC_CASE``) and method."""
        return max(
            max(r["mid_error_rad"], r["tip_error_rad"])
            for r in self.rows
            if r["case"] == case and r["method"] == method
        )

    def summary(self) -> list[tuple[str, str, str, float, float]]:
        """[(category, case, method, worst error [rad], mean estimate time [us])] for every row
        group."""
        out = []
        for name in self.static_case_names + [DYNAMIC_CASE]:
            for method in METHODS:
                first = next(r for r in self.rows if r["case"] == name and r["method"] == method)
                out.append(
                    (
                        first["category"],
                        name,
                        method,
                        self.worst_error(name, method),
                        first["estimate_us"],
                    )
                )
        return out


def run_estimator_validation(
    settings: Optional[EstimatorValidation] = None,
    progress: Optional[Callable[[str], Any]] = None,
    simulation_progress: Optional[Callable[[str], Optional[Callable[[float, float], Any]]]] = None,
) -> EstimatorValidationRun:
    """Run ``settings`` (an ``EstimatorValidation``, default the full run). ``progress(message)`` is
    told each case ("[k/n] category: name ..."); ``simulation_progress(label)`` (e.g.
    ``simulation.ProgressPrinter``) gives each simulation's ``progress(t, duration)`` callback.
    Returns ``EstimatorValidationRun``."""
    settings = EstimatorValidation() if settings is None else validate_config(settings)
    say = progress if progress is not None else (lambda message: None)
    watch = simulation_progress if simulation_progress is not None else (lambda label: None)
    model = experiment_model()
    estimators = {m: CurvatureEstimator(model, m) for m in METHODS}
    total = len(settings.cases) + 1
    rows = []
    for k, case in enumerate(settings.cases):
        say(f"[{k + 1}/{total}] {case.category}: {case.name} ...")
        q_true = equilibrium(model, case.torques, settings.settle, watch(case.name))
        bends = model.section_bends(q_true)
        for method, estimator in estimators.items():
            q, info, seconds = time_estimate(estimator, bends, settings.timing_repeats)
            errors = orientation_errors(model, q, q_true)
            for i in range(model.num_sections):
                rows.append(
                    {
                        "case": case.name,
                        "category": case.category,
                        "method": method,
                        "section": i,
                        "mid_error_rad": float(errors[i, 0]),
                        "tip_error_rad": float(errors[i, 1]),
                        "joint_error_rad": float(np.abs(q - q_true).max()),
                        "estimate_us": 1e6 * seconds,
                        "converged": info["converged"],
                    }
                )

    say(f"[{total}/{total}] dynamic: experiment 7 ...")
    model7, t, x, _ = run_experiment(
        TABLE_3_2[6], duration=settings.dynamic_duration, progress=watch("experiment 7")
    )
    every = max(1, int(round(settings.dynamic_sample_period / (t[1] - t[0]))))
    t, x = t[::every], x[::every]
    dynamic = {m: [] for m in METHODS}
    for method, estimator in estimators.items():
        warm = None
        for xi in x:
            q_true = xi[: model7.nq]
            q, _ = estimator.estimate(model7.section_bends(q_true), warm_start=warm)
            warm = q
            dynamic[method].append(orientation_errors(model7, q, q_true).max())
    dynamic = {m: np.array(errors) for m, errors in dynamic.items()}
    for method in METHODS:
        worst = float(dynamic[method].max())
        rows.append(
            {
                "case": DYNAMIC_CASE,
                "category": "dynamic",
                "method": method,
                "section": "all",
                "mid_error_rad": worst,
                "tip_error_rad": worst,
                "joint_error_rad": math.nan,
                "estimate_us": math.nan,
                "converged": True,
            }
        )
    return EstimatorValidationRun(settings, rows, t, dynamic)


__all__ = [
    "JOINTS",
    "EQUILIBRIUM_TOLERANCE",
    "DYNAMIC_CASE",
    "StaticCase",
    "default_cases",
    "quick_cases",
    "EstimatorValidation",
    "equilibrium",
    "time_estimate",
    "EstimatorValidationRun",
    "run_estimator_validation",
]
