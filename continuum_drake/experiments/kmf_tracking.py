"""KMF tracking on the OctArm (4.2.5, Figs. 4.9-4.13): the paths, runs, the study over mappings x
paths x seeds (and the leak fault of 4.3.1), and their metrics. The loop is
``continuum_drake.kmf.loop.MakeKmfDiagram``."""

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Optional, Union

import numpy as np
from numpy.typing import ArrayLike
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from continuum_drake.data.run_recording import AddRunRecorder
from continuum_drake.kinematics import block_tendon_jacobian
from continuum_drake.kmf import (
    MAPPINGS,
    IntegratorParams,
    KmfParams,
    mapping_matrix,
    saturate_pressures,
)
from continuum_drake.kmf.loop import KmfConfig, MakeKmfDiagram, kmf_model, set_regulators_at_rest
from continuum_drake.perception import KMF_CAMERA
from continuum_drake.simulation import run_diagram
from continuum_drake.slave import MuscleParams, muscle_actuation_map
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_int,
    require_nonnegative,
    require_time,
)

if TYPE_CHECKING:
    from continuum_drake.executors import (
        CaseFailure,
        DaskExecutor,
        InProcessExecutor,
        ProcessExecutor,
    )

PATHS = ("line", "lemniscate")

LEAK = 1.0e5
"""Pressure lost by the distal section's muscle 1 in the leak case [Pa] (chosen)."""

LOG_PERIOD = 0.1
"""Sampling period of the logged tip and goal index [s]."""


def line_path() -> np.ndarray:
    """The 4.2.5 line: 9 points from x = 0.2 to -0.2 m and back (17 goals), camera frame [m]."""
    xs = np.linspace(0.2, -0.2, 9)
    xs = np.concatenate([xs, xs[-2::-1]])
    return np.column_stack([xs, np.full(xs.size, 0.95), np.full(xs.size, -0.85)])


def lemniscate_path(
    a: float = 0.12, centre_height: float = 0.92, offset: float = 0.03, points: int = 19
) -> np.ndarray:
    """A lemniscate of Bernoulli (half-width a [m]) of ``points`` goals (start = end), centred
    at camera height ``centre_height`` [m], in a plane parallel to the arm's local XZ plane and
    ``offset`` [m] from it (camera frame). The dissertation gives neither its size nor its place;
    a = 0.12 m keeps every goal within reach of the 3, 4 and 6 DoF mappings
    (``static_reach_errors``; docs/errata.md)."""
    t = np.linspace(0.0, 2 * np.pi, points)
    x = a * np.cos(t) / (1 + np.sin(t) ** 2)
    y = a * np.sin(t) * np.cos(t) / (1 + np.sin(t) ** 2)
    return np.column_stack([x, centre_height + y, np.full(points, -0.85 + offset)])


def path(name: str) -> np.ndarray:
    """The goals (G x 3) of one of ``PATHS``."""
    require_choice("path", name, PATHS)
    return line_path() if name == "line" else lemniscate_path()


def static_reach_errors(
    mapping: str, goals: ArrayLike, restarts: int = 3, seed: int = 0
) -> np.ndarray:
    """Distance [m] from each goal of a path (camera frame) to the nearest static tip position
    the mapping can hold: least squares over the mapping's pressure directions (about the rest
    pressure, saturated and pair-limited like ``PrimitiveIntegrator``), each candidate solved
    for the hanging arm's equilibrium E(q) + G(q) = tau(p). Goals are taken in order, each
    started from the previous goal's solution (and from rest and ``restarts`` random points)."""
    from scipy.optimize import least_squares, root

    model = kmf_model()
    muscles = MuscleParams()
    D, y0 = muscle_actuation_map(model, muscles)
    limits = IntegratorParams(p_max=muscles.p_max, p_start=muscles.p_rest)
    R = block_tendon_jacobian([s.d for s in model.sections]) @ mapping_matrix(
        mapping, model.num_sections
    )
    scale = 1e5 / np.abs(R).max()
    X_CB = KMF_CAMERA.inverse()
    q_warm = [model.default_q()]

    def tip(z):
        tau = D @ saturate_pressures(muscles.p_rest + R @ (scale * z), limits) + y0
        q_warm[0] = root(lambda q: model.static_residual(q, tau), q_warm[0], method="hybr").x
        return X_CB.multiply(model.segment_transforms(q_warm[0])[-1][:3, 3])

    rng = np.random.default_rng(seed)
    z, errors = np.zeros(R.shape[1]), []
    for goal in np.asarray(goals, dtype=float):
        best = None
        for z0 in [z, np.zeros_like(z)] + [rng.uniform(-0.5, 0.5, z.size) for _ in range(restarts)]:
            q_warm[0] = model.default_q()
            result = least_squares(lambda zz: tip(zz) - goal, z0, diff_step=1e-3, max_nfev=100)
            if best is None or result.cost < best.cost:
                best = result
            if best.cost < 1e-8:
                break
        z = best.x
        errors.append(float(np.linalg.norm(best.fun)))
    return np.array(errors)


@dataclass
class KmfRun:
    """A finished KMF run: logs (every ``LOG_PERIOD``), the controller's record and summary."""

    mapping: str
    goals: np.ndarray
    times: np.ndarray
    tip: np.ndarray
    goal_index: np.ndarray
    explorations: int
    memory_size: int
    summary: dict = field(default_factory=dict)
    true_tip: Optional[np.ndarray] = None
    """The plant's tip (camera frame [m]) at ``times``; ``tip`` is what KMF read."""


def run_config(
    config: KmfConfig, progress: Optional[Callable[[float, float], Any]] = None
) -> KmfRun:
    """Run a ``KmfConfig`` until every goal is reached or ``config.duration`` [s]; returns
    ``KmfRun``."""
    builder = DiagramBuilder()
    loop = builder.AddNamedSystem("kmf_loop", MakeKmfDiagram(config))
    tip_log = LogVectorOutput(loop.GetOutputPort("tip_position"), builder, LOG_PERIOD)
    true_log = LogVectorOutput(loop.GetOutputPort("true_tip_position"), builder, LOG_PERIOD)
    goal_log = LogVectorOutput(loop.GetOutputPort("goal_index"), builder, LOG_PERIOD)
    AddRunRecorder(  # inside data.run_recording.recording_runs (a script's --bag)
        builder,
        f"kmf_{config.mapping}_{len(config.goals)}goals",
        loop.GetSubsystemByName("octarm").model,
        loop.GetOutputPort("state"),
        {
            name: loop.GetOutputPort(name)
            for name in ("tip_position", "true_tip_position", "goal_index", "pressures")
        },
        {
            "tip_position": ["m"] * 3,
            "true_tip_position": ["m"] * 3,
            "pressures": ["Pa"] * loop.GetOutputPort("pressures").size(),
        },
    )
    diagram = builder.Build()
    goals = np.asarray(config.goals, dtype=float)
    controller = loop.GetSubsystemByName("kmf")

    def done(simulator):
        context = controller.GetMyContextFromRoot(simulator.get_context())
        return controller.GetOutputPort("goal_index").Eval(context)[0] >= len(goals)

    run = run_diagram(
        diagram,
        config.duration,
        config.simulator_config,
        set_initial=lambda root, context: set_regulators_at_rest(loop, context),
        progress=progress,
        interval=5.0,
        stop=done,
    )
    context = run.simulator.get_context()
    tip, goal = tip_log.FindLog(context), goal_log.FindLog(context)
    controller_context = controller.GetMyContextFromRoot(context)
    result = KmfRun(
        config.mapping,
        goals,
        tip.sample_times(),
        tip.data().T,
        goal.data()[0],
        controller.explorations(controller_context),
        len(controller.memory(controller_context)),
        true_tip=true_log.FindLog(context).data().T,
    )
    result.summary = summarize_kmf(result, run.simulated, run.wall_time)
    return result


def run_kmf(
    mapping: str = "3dof",
    goals: Optional[ArrayLike] = None,
    duration: float = 300.0,
    params: Optional[KmfParams] = None,
    leak: float = 0.0,
    camera: str = "rendered",
    progress: Optional[Callable[[float, float], Any]] = None,
    sensing: str = "ground_truth",
) -> KmfRun:
    """Run KMF on ``goals`` (default ``line_path()``) until every goal is reached or ``duration``
    [s], reading the ``camera`` (``sensing`` "ground_truth") or the state estimator's tip from
    the noisy sensors ("estimated", ``KmfConfig.sensing``); returns a ``KmfRun``."""
    goals = line_path() if goals is None else np.asarray(goals, dtype=float)
    config = KmfConfig(
        mapping=mapping,
        goals=goals.tolist(),
        params=KmfParams() if params is None else params,
        leak=leak,
        camera=camera,
        duration=duration,
        sensing=sensing,
    )
    return run_config(config, progress)


def summarize_kmf(run: KmfRun, simulated: float, wall: float) -> dict[str, Any]:
    """Goals reached, time after the first goal, explorations, error at each goal (of the tip
    KMF read, and of the plant's), and the RMS error of KMF's tip reading [m]."""
    reached = int(run.goal_index.max()) if len(run.goal_index) else 0
    first = run.times[np.argmax(run.goal_index >= 1)] if np.any(run.goal_index >= 1) else None
    done = (
        run.times[np.argmax(run.goal_index >= len(run.goals))]
        if reached >= len(run.goals)
        else None
    )
    errors, true_errors = [], []
    for g in range(reached):
        k = max(int(np.argmax(run.goal_index >= g + 1)) - 1, 0)
        errors.append(float(np.linalg.norm(run.tip[k] - run.goals[g])))
        if run.true_tip is not None:
            true_errors.append(float(np.linalg.norm(run.true_tip[k] - run.goals[g])))
    extra = {}
    if run.true_tip is not None:
        seen = np.all(np.isfinite(run.tip), axis=1)
        extra["true_mean_error_at_goal_m"] = float(np.mean(true_errors)) if true_errors else None
        extra["rms_tip_reading_error_m"] = (
            float(np.sqrt(np.mean(np.sum((run.tip[seen] - run.true_tip[seen]) ** 2, axis=1))))
            if seen.any()
            else None
        )
    return {
        "goals": len(run.goals),
        "goals_reached": reached,
        "time_after_first_goal_s": None if (first is None or done is None) else float(done - first),
        "explorations": run.explorations,
        "memory": run.memory_size,
        "mean_error_at_goal_m": float(np.mean(errors)) if errors else None,
        "simulated_s": float(simulated),
        "real_time_factor": float(simulated / wall) if wall > 0 else None,
        **extra,
    }


@dataclass
class KmfCase:
    """One case of the study: a mapping on a path, with an optional leak [Pa]."""

    mapping: str = "3dof"
    path: str = "line"
    leak: float = 0.0

    def __post_init__(self):
        require_fields(self)
        require_choice("mapping", self.mapping, MAPPINGS)
        require_choice("path", self.path, PATHS)
        require_nonnegative("leak", self.leak)

    @property
    def label(self) -> str:
        return f"{self.mapping} {self.path}" + (
            f" leak {self.leak / 1e6:g} MPa" if self.leak else ""
        )


def _default_cases():
    return [KmfCase(m, p) for m in ("3dof", "4dof", "6dof") for p in PATHS] + [
        KmfCase("3dof", "line", LEAK)
    ]


@dataclass
class KmfStudy:
    """The study of ``diagrams/kmf_tracking.py``: every case over ``seeds`` seeds."""

    cases: list[KmfCase] = field(default_factory=_default_cases)
    seeds: int = 5
    line_duration: float = 600.0
    """Longest line run [s]."""
    lemniscate_duration: float = 1200.0
    """Longest lemniscate run [s] (19 goals; 6 DoF needs about 850 s)."""
    goals_per_path: int = 0
    """Use only the first goals of each path (0: all)."""
    camera: str = "rendered"
    quick: bool = False
    """A short check run: results are marked quick and get no verdict in the report."""

    def __post_init__(self):
        require_fields(self)
        if len(self.cases) == 0:
            raise ValueError("cases must list at least one KmfCase")
        require_int("seeds", self.seeds, 1)
        require_time("line_duration", self.line_duration)
        require_time("lemniscate_duration", self.lemniscate_duration)
        require_int("goals_per_path", self.goals_per_path, 0)
        require_choice("camera", self.camera, ("rendered", "ideal"))

    @classmethod
    def quick_study(cls) -> "KmfStudy":
        """One seed of the 3 DoF line's first 5 goals."""
        return cls(cases=[KmfCase()], seeds=1, goals_per_path=5, quick=True)

    def configs(self) -> Iterator[tuple[KmfCase, int, KmfConfig]]:
        """(case, seed, KmfConfig) for every run, in order."""
        for case in self.cases:
            goals = path(case.path)
            if self.goals_per_path:
                goals = goals[: self.goals_per_path]
            duration = self.lemniscate_duration if case.path == "lemniscate" else self.line_duration
            for seed in range(self.seeds):
                yield (
                    case,
                    seed,
                    KmfConfig(
                        mapping=case.mapping,
                        goals=goals.tolist(),
                        params=KmfParams(seed=seed),
                        leak=case.leak,
                        camera=self.camera,
                        duration=duration,
                    ),
                )


def summary_table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table over seeds per case: goals reached, time after the first goal, explorations,
    mean error at the goals (mean +- standard deviation over the seeds; times of completed runs)."""
    lines = [
        "| case | seeds | goals reached | time after 1st goal [s] | explorations "
        "| error at goals [cm] |",
        "|---|---|---|---|---|---|",
    ]
    cases = list(dict.fromkeys((r["mapping"], r["path"], float(r["leak_Pa"])) for r in rows))
    for mapping, path_name, leak in cases:
        sel = [
            r
            for r in rows
            if (r["mapping"], r["path"], float(r["leak_Pa"])) == (mapping, path_name, leak)
        ]
        times = [
            float(r["time_after_first_goal_s"])
            for r in sel
            if r["time_after_first_goal_s"] not in (None, "", "None")
        ]
        errors = [
            100 * float(r["mean_error_at_goal_m"])
            for r in sel
            if r["mean_error_at_goal_m"] not in (None, "", "None")
        ]
        reached = [int(r["goals_reached"]) for r in sel]
        name = KmfCase(mapping, path_name, leak).label
        time_text = (
            f"{np.mean(times):.0f} +- {np.std(times):.0f} (max {max(times):.0f})" if times else "-"
        )
        error_text = f"{np.mean(errors):.2f} +- {np.std(errors):.2f}" if errors else "-"
        explorations = [float(r["explorations"]) for r in sel]
        lines.append(
            f"| {name} | {len(sel)} | {min(reached)}-{max(reached)} of {sel[0]['goals']} "
            f"| {time_text} | "
            f"{np.mean(explorations):.0f} +- {np.std(explorations):.0f} | {error_text} |"
        )
    return "\n".join(lines) + "\n"


__all__ = [
    "PATHS",
    "LEAK",
    "line_path",
    "lemniscate_path",
    "path",
    "static_reach_errors",
    "KmfRun",
    "run_config",
    "run_kmf",
    "summarize_kmf",
    "KmfCase",
    "KmfStudy",
    "summary_table",
]


def run_study_case(item: tuple[KmfCase, int, KmfConfig]) -> tuple[dict[str, Any], KmfRun]:
    """One (case, seed, KmfConfig) of ``KmfStudy.configs()``: (row of the results table, the
    ``KmfRun``), its progress on the running process's stderr. Module level, so that worker
    processes can run it."""
    from continuum_drake.simulation import ProgressPrinter

    case, seed, config = item
    run = run_config(config, progress=ProgressPrinter(f"{case.label} seed {seed}"))
    return {
        "mapping": case.mapping,
        "path": case.path,
        "leak_Pa": case.leak,
        "seed": seed,
        **run.summary,
    }, run


def run_kmf_study(
    study: KmfStudy,
    executor: Optional[Union["InProcessExecutor", "ProcessExecutor", "DaskExecutor"]] = None,
    progress: Optional[Callable[[int, int], Any]] = None,
) -> tuple[list[dict[str, Any]], list[KmfRun], list["CaseFailure"]]:
    """Every run of ``study`` on ``executor`` (``continuum_drake.executors``; default
    in-process), ``progress(done, total)`` as runs finish. Returns (rows, runs, failures): the
    table rows and ``KmfRun`` of the runs that finished, in the study's order, and the
    ``CaseFailure`` of any that raised (each with its case and seed)."""
    from continuum_drake.executors import CaseFailure, InProcessExecutor

    items = list(study.configs())
    results = (InProcessExecutor() if executor is None else executor).map(
        run_study_case, items, progress
    )
    done = [r for r in results if not isinstance(r, CaseFailure)]
    return (
        [row for row, _ in done],
        [run for _, run in done],
        [r for r in results if isinstance(r, CaseFailure)],
    )
