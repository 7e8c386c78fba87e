"""The Table 3.2 experiments on the two-section OctArm of Table 3.1 (and Fig. 3.15's rerun).

Each experiment drives the four joint groups of a two-section model (the u and v joints of the
proximal section "m" and of the distal section "t") with a step at t = 5 s (u_5(t) in Table
3.2), optionally times a sinusoid (experiment 7). "tau applied to the u-designated joints of a
section" means every u joint of that section. Diagrams come from ``pcc.MakePccDiagram``; runs
use ``pcc.default_simulator_config()`` unless told otherwise. ``PccStepStudy`` and
``run_pcc_step_study`` are the runs of ``diagrams/pcc_step_response.py``.
"""

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Optional

import numpy as np
from numpy.typing import ArrayLike
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig
from pydrake.systems.framework import Diagram, DiagramBuilder, System, TriggerType
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from continuum_drake.data.run_recording import record_trajectory
from continuum_drake.params import HANGING, OCTARM_CH3, SectionParams
from continuum_drake.pcc import (
    DYNAMICS,
    MakePccDiagram,
    PccModel,
    StepTorques,
    default_simulator_config,
)
from continuum_drake.pcc.diagram import PLANTS
from continuum_drake.pcc.model import JOINT_PLACEMENTS
from continuum_drake.simulation import run_diagram
from continuum_drake.validation import (
    TIME_RANGE,
    require,
    require_between,
    require_choice,
    require_fields,
    require_int,
    require_positive,
    validate_config,
)

STEP_TIME = 5.0
"""Time of the Heaviside step u_5(t) [s]."""

DEFAULT_DURATION = 20.0
"""Simulated time of each experiment [s] (15 s after the step: every mode settles)."""

LOG_PERIOD = 0.01
"""Sampling period of the logged state [s] (sampled from the integrator's dense output)."""


@dataclass
class Signal:
    """u_5(t) (gain + amplitude sin(omega t + phase)) [N m]."""

    gain: float = 0.0
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0

    def __call__(self, t):
        if t < STEP_TIME:
            return 0.0
        return self.gain + self.amplitude * math.sin(self.omega * t + self.phase)

    def __post_init__(self):
        require_fields(self)  # gain, amplitude, omega, phase: finite numbers


@dataclass
class Experiment:
    """One row of Table 3.2: inputs on the proximal (m) and distal (t) u and v joints."""

    number: int = 1
    name: str = ""
    tau_um: Signal = field(default_factory=Signal)
    tau_vm: Signal = field(default_factory=Signal)
    tau_ut: Signal = field(default_factory=Signal)
    tau_vt: Signal = field(default_factory=Signal)
    damping_scale: float = 1.0
    """Multiplier on every section's damping (Fig. 3.15 reruns experiment 5 with more)."""

    def __post_init__(self):
        require_fields(self)
        require_int("number", self.number, 1)
        require_between("damping_scale", self.damping_scale, 1e-6, 1e6)

    @property
    def slug(self) -> str:
        return f"exp{self.number}" + ("_damped" if self.damping_scale != 1.0 else "")


ONE = Signal(gain=1.0)

TABLE_3_2 = (
    Experiment(1, "Distal actuation", tau_ut=ONE),
    Experiment(2, "Proximal actuation (u-axes)", tau_um=ONE),
    Experiment(3, "Proximal actuation (v-axes)", tau_vm=ONE),
    Experiment(4, "Two-section motion (v-axes)", tau_vm=ONE, tau_vt=ONE),
    # Table 3.2 and the text put experiment 5's inputs on the u joints (its title says v).
    Experiment(5, "S-bend (opposing axes)", tau_um=Signal(gain=-2.0), tau_ut=ONE),
    Experiment(6, "Orthogonal bending planes", tau_vm=ONE, tau_ut=ONE),
    Experiment(
        7,
        "Dynamic two-section motion",
        tau_um=Signal(amplitude=2.0, omega=2.0),
        tau_vm=Signal(amplitude=2.0, omega=2.0, phase=math.pi / 2),
        tau_vt=ONE,
    ),
)
"""The seven experiments of Table 3.2."""

FIG_3_15_DAMPING_SCALE = 3.0
"""Fig. 3.15's damping increase is not quantified in the text; chosen: three times."""

FIG_3_15 = replace(TABLE_3_2[4], damping_scale=FIG_3_15_DAMPING_SCALE)
"""Experiment 5 rerun with larger damping (Fig. 3.15)."""


def experiment_model(
    experiment: Optional[Experiment] = None,
    segments_per_section: int = 2,
    sections: Sequence[SectionParams] = OCTARM_CH3,
    gravity: ArrayLike = HANGING,
    joint_placement: str = "base",
) -> PccModel:
    """The hanging Table 3.1 model, with the experiment's damping scale applied (the
    dissertation's joints at the segments' bases unless ``joint_placement="midpoint"``)."""
    scale = 1.0 if experiment is None else experiment.damping_scale
    if scale != 1.0:
        sections = tuple(replace(s, b_u=s.b_u * scale, b_v=s.b_v * scale) for s in sections)
    if not all(isinstance(s, SectionParams) for s in sections):
        raise ValueError("sections must be SectionParams")
    return PccModel(
        sections,
        segments_per_section=segments_per_section,
        gravity=gravity,
        joint_placement=joint_placement,
    )


def experiment_torques(
    model: PccModel, experiment: Experiment, step_time: float = STEP_TIME
) -> StepTorques:
    """StepTorques for a Table 3.2 experiment on a two-section, non-extensible model.

    The experiment's four signals go on every u and v joint of the proximal (section 0)
    and distal (section 1) sections, from ``step_time`` [s] (Table 3.2: 5 s).
    """
    if model.num_sections != 2 or model.extensible:
        raise ValueError("Table 3.2 experiments need a two-section, non-extensible PccModel")
    arrays = [np.zeros(model.nq) for _ in range(4)]
    n = model.segments_per_section
    for section, (su, sv) in enumerate(
        ((experiment.tau_um, experiment.tau_vm), (experiment.tau_ut, experiment.tau_vt))
    ):
        for j in range(section * n, (section + 1) * n):
            for index, signal in ((model.u_index[j], su), (model.v_index[j], sv)):
                for array, value in zip(
                    arrays, (signal.gain, signal.amplitude, signal.omega, signal.phase)
                ):
                    array[index] = value
    return StepTorques(*arrays, step_time=step_time)


def every_section_step(
    model: PccModel, bend_torque: float = 1.0, axial_force: float = 0.0
) -> StepTorques:
    """StepTorques with a step of ``bend_torque`` [N m] on every v joint of every section
    (and ``axial_force`` [N] on every arc length when extensible)."""
    gain = np.zeros(model.nq)
    gain[model.v_index] = bend_torque
    if model.extensible:
        gain[model.s_index] = axial_force
    return StepTorques(gain, step_time=STEP_TIME)


def build_experiment_diagram(
    model: PccModel, torques: System, plant: str = "pcc", dynamics: str = "compiled"
) -> tuple[Diagram, VectorLogSink]:
    """``MakePccDiagram(model, torques, plant, dynamics)`` and a logger of its ``state``. The
    logger records only forced publishes, so it never ends an integrator step; ``simulate``
    fills it every LOG_PERIOD from the run's dense output. Returns (diagram, logger)."""
    builder = DiagramBuilder()
    experiment = builder.AddNamedSystem(
        "pcc_step_response", MakePccDiagram(model, torques, plant, dynamics)
    )
    logger = LogVectorOutput(experiment.GetOutputPort("state"), builder, {TriggerType.kForced}, 0.0)
    return builder.Build(), logger


def simulate(
    diagram: Diagram,
    logger: VectorLogSink,
    duration: float = DEFAULT_DURATION,
    simulator_config: Optional[SimulatorConfig] = None,
    q0: Optional[ArrayLike] = None,
    progress: Optional[Callable[[float, float], Any]] = None,
    recorded_as: Optional[tuple[str, PccModel]] = None,
) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Run a ``build_experiment_diagram`` from rest (or from joint angles q0) with
    ``simulator_config`` (default ``pcc.default_simulator_config()``); returns (times, states,
    stats): the state every LOG_PERIOD from the run's dense output (cubic Hermite between
    steps, ``run_diagram``; also put into ``logger``'s log), and stats with the wall time,
    integrator counts (the dense output's one derivative per step not among them) and the
    real-time factor, the sampling included. ``recorded_as`` = (label, model): inside
    ``data.run_recording.recording_runs``, the sampled states are written to a bag ``label``
    (``record_trajectory``: a periodic recorder would end integrator steps)."""
    require_positive("duration", duration)
    config = default_simulator_config() if simulator_config is None else simulator_config
    if not isinstance(config, SimulatorConfig):
        raise ValueError(f"simulator_config must be a SimulatorConfig, got {type(config).__name__}")

    def set_initial(root, context):
        if q0 is not None:
            plant = root.GetSubsystemByName("pcc_step_response").GetSubsystemByName("plant")
            plant_context = plant.GetMyMutableContextFromRoot(context)
            x = plant_context.get_continuous_state_vector().CopyToVector()
            x[: len(q0)] = q0
            plant_context.SetContinuousState(x)

    if diagram.num_continuous_states() != logger.get_input_port().size():
        raise ValueError(
            f"simulate needs a diagram whose continuous state is the logged state "
            f"({diagram.num_continuous_states()} != {logger.get_input_port().size()})"
        )
    run = run_diagram(
        diagram,
        duration,
        config,
        set_initial=set_initial,
        progress=progress,
        interval=duration if progress is None else 1.0,
        dense_output=True,
    )
    integrator = run.simulator.get_integrator()
    start = time.perf_counter()
    times = LOG_PERIOD * np.arange(
        math.floor(duration / LOG_PERIOD + 1e-9) + 1
    )  # the end too, when on the grid
    states = run.dense_output(np.minimum(times, run.simulated))
    log = logger.FindMutableLog(run.simulator.get_mutable_context())
    for t, x in zip(times, states):
        log.AddData(t, x)
    wall = run.wall_time + time.perf_counter() - start  # the sampling is part of the run's cost
    stats = {
        "wall_time": wall,
        "steps": integrator.get_num_steps_taken(),
        "derivative_evaluations": integrator.get_num_derivative_evaluations(),
        "real_time_factor": run.simulated / wall,
    }
    if recorded_as is not None:
        record_trajectory(*recorded_as, times, states)
    return times, states, stats


def run_experiment(
    experiment: Experiment,
    duration: float = DEFAULT_DURATION,
    segments_per_section: int = 2,
    plant: str = "pcc",
    dynamics: str = "compiled",
    simulator_config: Optional[SimulatorConfig] = None,
    progress: Optional[Callable[[float, float], Any]] = None,
    joint_placement: str = "base",
) -> tuple[PccModel, np.ndarray, np.ndarray, dict[str, float]]:
    """Build and simulate one experiment; returns (model, times, states [q, qd], stats)."""
    model = experiment_model(experiment, segments_per_section, joint_placement=joint_placement)
    diagram, logger = build_experiment_diagram(
        model, experiment_torques(model, experiment), plant, dynamics
    )
    times, states, stats = simulate(
        diagram,
        logger,
        duration,
        simulator_config,
        progress=progress,
        recorded_as=(f"{experiment.slug}_{plant}", model),
    )
    return model, times, states, stats


# ----- the study of diagrams/pcc_step_response.py ------------------------------------------------

EXPERIMENTS = {e.slug: e for e in TABLE_3_2 + (FIG_3_15,)}
"""Table 3.2's experiments and Fig. 3.15's rerun by slug: exp1 ... exp7, exp5_damped."""


def joint_labels(model: PccModel) -> list[str]:
    """Joint names in q order: u1, v1, u2, v2, ... (segments counted from the base)."""
    labels = [None] * model.nq
    for j in range(model.num_segments):
        labels[model.u_index[j]] = f"u{j + 1}"
        labels[model.v_index[j]] = f"v{j + 1}"
    return labels


def validate_simulator_config(name: str, config: object) -> None:
    """``ValueError`` naming ``name``'s field unless ``config`` is a usable ``SimulatorConfig``."""
    if not isinstance(config, SimulatorConfig):
        raise ValueError(f"{name} must be a SimulatorConfig, got {type(config).__name__}")
    require_choice(f"{name}.integration_scheme", config.integration_scheme, GetIntegrationSchemes())
    require_positive(f"{name}.max_step_size", config.max_step_size)
    require_positive(f"{name}.accuracy", config.accuracy)
    require(
        f"{name}.start_time",
        config.start_time,
        lambda x: x == 0.0,
        "0 (runs start at rest at t = 0)",
    )


@dataclass
class PccStepStudy:
    """The runs of ``diagrams/pcc_step_response.py`` (defaults: every experiment at full
    length)."""

    experiments: list[str] = field(default_factory=lambda: list(EXPERIMENTS))
    """Slugs of ``EXPERIMENTS`` to run, in order."""
    duration: float = DEFAULT_DURATION
    """Simulated time of each experiment [s] (the step is at 5 s)."""
    segments_per_section: int = 2
    joint_placement: str = "base"
    """``PccModel``'s joint placement: "base" (the dissertation's) or "midpoint"."""
    plant: str = "pcc"
    """``pcc.MakePccDiagram``'s plant: "pcc" (PccPlant) or "multibody"."""
    dynamics: str = "compiled"
    """PccPlant's dynamics algorithm (``pcc.DYNAMICS``)."""
    simulator: SimulatorConfig = field(default_factory=default_simulator_config)
    """Drake's integrator settings (default ``pcc.default_simulator_config()``)."""
    quick: bool = False
    """A short check run: results are marked quick and get no verdict in the report."""

    def __post_init__(self):
        require_fields(self)
        if len(self.experiments) == 0:
            raise ValueError(f"experiments must name at least one of {tuple(EXPERIMENTS)}")
        for slug in self.experiments:
            require_choice("experiments[...]", slug, tuple(EXPERIMENTS))
        require(
            "duration",
            self.duration,
            lambda x: STEP_TIME < x <= TIME_RANGE[1],
            f"a time in ({STEP_TIME}, {TIME_RANGE[1]:g}] s (after the step time)",
        )
        require_int("segments_per_section", self.segments_per_section, 1)
        require_choice("joint_placement", self.joint_placement, JOINT_PLACEMENTS)
        require_choice("plant", self.plant, PLANTS)
        require_choice("dynamics", self.dynamics, DYNAMICS)
        validate_simulator_config("simulator", self.simulator)

    @classmethod
    def quick_study(cls) -> "PccStepStudy":
        """Experiment 4 for 12 s (7 s after the step)."""
        return cls(experiments=["exp4"], duration=12.0, quick=True)

    def selected(self) -> list[Experiment]:
        """The ``Experiment``s to run, in order."""
        return [EXPERIMENTS[slug] for slug in self.experiments]


def study_diagram(settings: PccStepStudy, experiment: Optional[Experiment] = None) -> Diagram:
    """The block diagram of one experiment of ``settings`` (default its first), for drawing."""
    experiment = settings.selected()[0] if experiment is None else experiment
    model = experiment_model(
        experiment, settings.segments_per_section, joint_placement=settings.joint_placement
    )
    diagram, _ = build_experiment_diagram(
        model, experiment_torques(model, experiment), settings.plant, settings.dynamics
    )
    return diagram


@dataclass
class PccStepRun:
    """One finished experiment: logged ``times`` [s] and ``states`` [q, qd], the run's ``stats``,
    and the final static check: torques ``tau_final`` [N m] and ``static_residual`` E + G - tau
    [N m] at the last state."""

    experiment: Experiment
    model: PccModel
    times: np.ndarray
    states: np.ndarray
    stats: dict
    tau_final: np.ndarray
    static_residual: np.ndarray

    @property
    def q(self) -> np.ndarray:
        """Joint angles [rad] over time (samples, nq)."""
        return self.states[:, : self.model.nq]

    @property
    def max_residual(self) -> float:
        """Largest |E + G - tau| [N m] at the last state (about 0 when the arm has settled)."""
        return float(np.abs(self.static_residual).max())

    def final_bends(self) -> np.ndarray:
        """Each section's (u, v) bend [rad] at the last state."""
        return self.model.section_bends(self.q[-1])


def run_pcc_step_study(
    settings: Optional[PccStepStudy] = None,
    progress: Optional[Callable[[str], Any]] = None,
    simulation_progress: Optional[Callable[[str], Optional[Callable[[float, float], Any]]]] = None,
) -> list[PccStepRun]:
    """Run ``settings`` (a ``PccStepStudy``, default every experiment at full length).
    ``progress(message)`` is told each experiment ("[k/n] exp4: ...");
    ``simulation_progress(label)`` (e.g. ``simulation.ProgressPrinter``) gives each simulation's
    ``progress(t, duration)`` callback. Returns a list of ``PccStepRun``."""
    settings = PccStepStudy() if settings is None else validate_config(settings)
    say = progress if progress is not None else (lambda message: None)
    watch = simulation_progress if simulation_progress is not None else (lambda label: None)
    experiments = settings.selected()
    runs = []
    for k, experiment in enumerate(experiments):
        say(f"[{k + 1}/{len(experiments)}] {experiment.slug}: {experiment.name} ...")
        model, times, states, stats = run_experiment(
            experiment,
            settings.duration,
            settings.segments_per_section,
            settings.plant,
            settings.dynamics,
            settings.simulator,
            progress=watch(experiment.slug),
            joint_placement=settings.joint_placement,
        )
        tau = experiment_torques(model, experiment).value(times[-1])
        residual = model.static_residual(states[-1, : model.nq], tau)
        runs.append(
            PccStepRun(
                experiment, model, times, states, stats, np.asarray(tau), np.asarray(residual)
            )
        )
    return runs


__all__ = [
    "STEP_TIME",
    "DEFAULT_DURATION",
    "LOG_PERIOD",
    "Signal",
    "Experiment",
    "ONE",
    "TABLE_3_2",
    "FIG_3_15_DAMPING_SCALE",
    "FIG_3_15",
    "StepTorques",
    "experiment_model",
    "experiment_torques",
    "every_section_step",
    "build_experiment_diagram",
    "simulate",
    "run_experiment",
    "EXPERIMENTS",
    "joint_labels",
    "validate_simulator_config",
    "PccStepStudy",
    "study_diagram",
    "PccStepRun",
    "run_pcc_step_study",
]
