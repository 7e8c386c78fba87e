"""The Table 3.2 experiments on the two-section OctArm of Table 3.1, as Drake diagrams.

Each experiment drives the four joint groups of a two-section model (the u and v joints of
the proximal section "m" and of the distal section "t") with a step at t = 5 s
(u_5(t) in Table 3.2), optionally times a sinusoid (experiment 7). "tau applied to the
u-designated joints of a section" means every u joint of that section.

Default integration (``DEFAULT_INTEGRATOR``): the plant is stiff (at the straight pose the
linearisation has eigenvalues down to about -3100 1/s from the heavy damping of the light
segments, against slow modes near -6 +- 8j 1/s), so an explicit Runge-Kutta method is
stability-limited to sub-millisecond steps. The experiments use Drake's L-stable
error-controlled ``radau3`` with target accuracy 1e-3; ``make bench`` checks it against an
error-controlled reference at accuracy 1e-8 (``pcc_rtf_2section_max_error_rad``).
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from continuum_drake.params import OCTARM_CH3, SectionParams
from continuum_drake.pcc import PccModel, PccPlant

STEP_TIME = 5.0
"""Time of the Heaviside step u_5(t) [s]."""

DEFAULT_DURATION = 20.0
"""Simulated time of each experiment [s] (15 s after the step: every mode settles)."""

DEFAULT_INTEGRATOR = {"scheme": "radau3", "accuracy": 1e-3, "max_step": 0.02}
"""Integrator used by the experiments and the benchmark (see module docstring)."""

LOG_PERIOD = 0.01
"""Sampling period of the logged state [s]."""


@dataclass(frozen=True)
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


@dataclass(frozen=True)
class Experiment:
    """One row of Table 3.2: inputs on the proximal (m) and distal (t) u and v joints."""

    number: int
    name: str
    tau_um: Signal = field(default_factory=Signal)
    tau_vm: Signal = field(default_factory=Signal)
    tau_ut: Signal = field(default_factory=Signal)
    tau_vt: Signal = field(default_factory=Signal)
    damping_scale: float = 1.0
    """Multiplier on every section's damping (Fig. 3.15 reruns experiment 5 with more)."""

    @property
    def slug(self):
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
    Experiment(7, "Dynamic two-section motion",
               tau_um=Signal(amplitude=2.0, omega=2.0),
               tau_vm=Signal(amplitude=2.0, omega=2.0, phase=math.pi / 2),
               tau_vt=ONE),
)
"""The seven experiments of Table 3.2."""

FIG_3_15_DAMPING_SCALE = 3.0
"""Fig. 3.15's damping increase is not quantified in the text; chosen: three times."""

FIG_3_15 = replace(TABLE_3_2[4], damping_scale=FIG_3_15_DAMPING_SCALE)
"""Experiment 5 rerun with larger damping (Fig. 3.15)."""


def experiment_model(experiment=None, segments_per_section=2, sections=OCTARM_CH3, gravity=(0.0, 0.0, 9.81)):
    """The hanging Table 3.1 model, with the experiment's damping scale applied."""
    scale = 1.0 if experiment is None else experiment.damping_scale
    if scale != 1.0:
        sections = tuple(replace(s, b_u=s.b_u * scale, b_v=s.b_v * scale) for s in sections)
    assert all(isinstance(s, SectionParams) for s in sections)
    return PccModel(sections, segments_per_section=segments_per_section, gravity=gravity)


class StepTorques(LeafSystem):
    """Generalized forces u_5(t) (gain + amplitude sin(omega t + phase)), per coordinate.

    .. pydrake_system::

        name: StepTorques
        output_ports:
        - tau

    ``tau`` (nq) [N m on joints, N on arc lengths]; zero before STEP_TIME.
    """

    def __init__(self, gain, amplitude=None, omega=None, phase=None):
        super().__init__()
        gain = np.asarray(gain, dtype=float)
        fill = lambda x: np.zeros_like(gain) if x is None else np.asarray(x, dtype=float)  # noqa: E731
        amplitude, omega, phase = fill(amplitude), fill(omega), fill(phase)
        for name, x in (("gain", gain), ("amplitude", amplitude), ("omega", omega), ("phase", phase)):
            if x.shape != gain.shape or gain.ndim != 1 or not np.all(np.isfinite(x)):
                raise ValueError(f"{name} must be a finite vector of length {gain.size}")
        self._gain, self._amplitude, self._omega, self._phase = gain, amplitude, omega, phase
        self._sinusoidal = bool(np.any(amplitude))
        self.DeclareVectorOutputPort("tau", BasicVector(gain.size), self._calc)

    def value(self, t):
        """tau(t)."""
        if t < STEP_TIME:
            return np.zeros_like(self._gain)
        if not self._sinusoidal:
            return self._gain
        return self._gain + self._amplitude * np.sin(self._omega * t + self._phase)

    def _calc(self, context, output):
        output.SetFromVector(self.value(context.get_time()))


def experiment_torques(model, experiment):
    """StepTorques for a Table 3.2 experiment on a two-section, non-extensible model.

    The experiment's four signals go on every u and v joint of the proximal (section 0)
    and distal (section 1) sections.
    """
    if model.num_sections != 2 or model.extensible:
        raise ValueError("Table 3.2 experiments need a two-section, non-extensible PccModel")
    arrays = [np.zeros(model.nq) for _ in range(4)]
    n = model.segments_per_section
    for section, (su, sv) in enumerate(((experiment.tau_um, experiment.tau_vm),
                                        (experiment.tau_ut, experiment.tau_vt))):
        for j in range(section * n, (section + 1) * n):
            for index, signal in ((model.u_index[j], su), (model.v_index[j], sv)):
                for array, value in zip(arrays, (signal.gain, signal.amplitude, signal.omega, signal.phase)):
                    array[index] = value
    return StepTorques(*arrays)


def every_section_step(model, bend_torque=1.0, axial_force=0.0):
    """StepTorques with a step of ``bend_torque`` [N m] on every v joint of every section
    (and ``axial_force`` [N] on every arc length when extensible)."""
    gain = np.zeros(model.nq)
    gain[model.v_index] = bend_torque
    if model.extensible:
        gain[model.s_index] = axial_force
    return StepTorques(gain)


def build_experiment_diagram(model, torques, plant="pcc", dynamics="multibody"):
    """Diagram: torques (e.g. ``experiment_torques``) -> plant; state logged every LOG_PERIOD.

    ``plant`` is "pcc" (``PccPlant``) or "multibody" (``make_multibody_diagram``).
    Returns (diagram, logger).
    """
    from continuum_drake.multibody import make_multibody_diagram

    builder = DiagramBuilder()
    source = builder.AddNamedSystem("input", torques)
    if plant == "pcc":
        system = builder.AddNamedSystem("plant", PccPlant(model, dynamics))
        builder.Connect(source.get_output_port(0), system.GetInputPort("tau"))
        state = system.GetOutputPort("state")
    elif plant == "multibody":
        mbd, _ = make_multibody_diagram(model)
        system = builder.AddNamedSystem("plant", mbd)
        builder.Connect(source.get_output_port(0), system.GetInputPort("tau"))
        state = system.GetOutputPort("state")
    else:
        raise ValueError(f"plant must be 'pcc' or 'multibody', got {plant!r}")
    logger = LogVectorOutput(state, builder, LOG_PERIOD)
    return builder.Build(), logger


def configure_integrator(simulator, scheme, accuracy=None, max_step=0.02, fixed_step=None):
    """Set the simulator's integrator: error-controlled at ``accuracy`` or fixed ``fixed_step``."""
    integrator = ResetIntegratorFromFlags(simulator, scheme, fixed_step or max_step)
    if fixed_step is not None:
        integrator.set_fixed_step_mode(True)
    elif accuracy is not None:
        integrator.set_target_accuracy(accuracy)
    return integrator


def simulate(diagram, logger, duration=DEFAULT_DURATION, integrator=None, q0=None):
    """Run the diagram from rest (or from joint angles q0); returns (times, states, stats).

    ``integrator`` is a dict of ``configure_integrator`` arguments (default
    DEFAULT_INTEGRATOR). ``stats`` has wall time and integrator counts.
    """
    import time

    if not (isinstance(duration, (int, float)) and duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    simulator = Simulator(diagram)
    settings = dict(DEFAULT_INTEGRATOR if integrator is None else integrator)
    integ = configure_integrator(simulator, **settings)
    context = simulator.get_mutable_context()
    if q0 is not None:
        plant_context = diagram.GetSubsystemByName("plant").GetMyMutableContextFromRoot(context)
        x = plant_context.get_continuous_state_vector().CopyToVector()
        x[: len(q0)] = q0
        plant_context.SetContinuousState(x)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    log = logger.FindLog(context)
    stats = {"wall_time": wall, "steps": integ.get_num_steps_taken(),
             "derivative_evaluations": integ.get_num_derivative_evaluations(),
             "real_time_factor": duration / wall}
    return log.sample_times(), log.data().T, stats


def run_experiment(experiment, duration=DEFAULT_DURATION, segments_per_section=2, plant="pcc",
                   dynamics="multibody", integrator=None):
    """Build and simulate one experiment; returns (model, times, states [q, qd], stats)."""
    model = experiment_model(experiment, segments_per_section)
    diagram, logger = build_experiment_diagram(model, experiment_torques(model, experiment), plant, dynamics)
    times, states, stats = simulate(diagram, logger, duration, integrator)
    return model, times, states, stats
