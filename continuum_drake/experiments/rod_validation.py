"""The PCC plant against continuum mechanics: the study of ``diagrams/rod_theory.py``.

Three references nobody here wrote: the exact elastica (``rod_theory.elastica_cantilever``,
scipy's boundary-value solver) for distributed and tip loads, planar and out of plane;
Euler-Bernoulli's bending frequencies; and PyElastica's Cosserat rods (``pyelastica``) for a
section's response to a step end moment, compared in time. Each is run for both joint
placements over a range of segment counts, with the observed order of convergence. Derivations
and measured numbers: docs/rod_theory.md.
"""

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np
from numpy.typing import ArrayLike

from continuum_drake.params import SectionParams
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.model import JOINT_PLACEMENTS
from continuum_drake.rod_theory import (
    bending_stiffness,
    cantilever_frequencies,
    elastica_cantilever,
    pcc_bending_frequencies,
    pcc_static_shape,
    rod_section,
)
from continuum_drake.validation import require, require_fields, require_int, require_positive


@dataclass(frozen=True)
class Rod:
    """A uniform solid circular rod clamped at its base: ``length`` [m], ``radius`` [m],
    ``density`` [kg/m^3], ``youngs_modulus`` [Pa], shear modulus E / 3 (Poisson's ratio 0.5,
    PyElastica's default)."""

    length: float = 1.0
    radius: float = 0.002
    density: float = 1000.0
    youngs_modulus: float = 1.6354e9

    def __post_init__(self):
        for name in ("length", "radius", "density", "youngs_modulus"):
            require_positive(name, getattr(self, name))

    @property
    def EI(self) -> float:
        """Bending stiffness [N m^2]."""
        return self.youngs_modulus * math.pi * self.radius**4 / 4.0

    @property
    def mass_per_length(self) -> float:
        """[kg/m]"""
        return self.density * math.pi * self.radius**2

    def section(self, damping: float = 0.0) -> SectionParams:
        """The rod as one ``SectionParams`` (``rod_theory.rod_section``)."""
        return rod_section(self.length, self.radius, self.youngs_modulus, self.density, damping)

    def model(
        self, segments: int, placement: str = "base", gravity: ArrayLike = (0.0, 0.0, 0.0)
    ) -> PccModel:
        """The rod as a one-section ``PccModel``."""
        return PccModel([self.section()], segments, gravity=gravity, joint_placement=placement)


SLENDER_ROD = Rod()
"""1 m long, 4 mm across, 1000 kg/m^3, E chosen so that its weight gives w L^3 / EI = 6 (a large
deflection: the tip drops to about 55% of L sideways): for the statics and the frequencies
(slender, so Euler-Bernoulli's neglect of rotary inertia holds)."""

SOFT_ROD = Rod(radius=0.02, youngs_modulus=1.6354e7)
"""1 m long, 4 cm across, 1000 kg/m^3, E = 16 MPa (the same w L^3 / EI = 6): a soft section for
the dynamic comparison with PyElastica (its waves are slow enough for explicit steps of 0.1 ms)."""

GRAVITY = 9.81
"""[m/s^2]"""


@dataclass(frozen=True)
class LoadCase:
    """A cantilever load: ``gravity`` acting on the rod's mass (its direction in the base frame,
    magnitude ``GRAVITY``) and a ``tip_force`` in units of EI / L^2 (so the deflection does not
    depend on the rod's stiffness)."""

    name: str
    gravity: tuple = (0.0, 0.0, 0.0)
    tip_force: tuple = (0.0, 0.0, 0.0)


LOAD_CASES = (
    LoadCase("weight", gravity=(GRAVITY, 0.0, 0.0)),
    LoadCase("tip_force", tip_force=(3.0, 0.0, 0.0)),
    LoadCase(
        "weight_out_of_plane", gravity=(GRAVITY * math.cos(0.5), GRAVITY * math.sin(0.5), 0.0)
    ),
    LoadCase("weight_and_tip_force_3d", gravity=(GRAVITY, 0.0, 0.0), tip_force=(0.0, 2.0, -0.5)),
)
"""The rod under its own weight across its axis (w L^3 / EI = 6 for ``SLENDER_ROD``), a tip force
of 3 EI / L^2 across it, the weight in a plane 0.5 rad from the joints' x-z plane, and the weight
with a tip force out of its plane (a non-planar elastica)."""


def load_vectors(rod: Rod, case: LoadCase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(gravity [m/s^2], distributed force [N/m], tip force [N]) of ``case`` on ``rod``."""
    gravity = np.asarray(case.gravity, dtype=float)
    return (
        gravity,
        rod.mass_per_length * gravity,
        np.asarray(case.tip_force, dtype=float) * rod.EI / rod.length**2,
    )


def observed_order(segments: Sequence[int], errors: ArrayLike) -> np.ndarray:
    """log2 of successive error ratios per doubling of the segment count (the order p of an
    error C / n^p)."""
    segments, errors = np.asarray(segments, dtype=float), np.asarray(errors, dtype=float)
    return np.log(errors[:-1] / errors[1:]) / np.log(segments[1:] / segments[:-1])


@dataclass
class RodStudy:
    """The runs of ``diagrams/rod_theory.py`` (defaults: the full study)."""

    segments: list[int] = field(default_factory=lambda: [2, 4, 8, 16, 32])
    """Segment counts of the convergence studies (doubling)."""
    placements: list[str] = field(default_factory=lambda: list(JOINT_PLACEMENTS))
    dynamic_segments: list[int] = field(default_factory=lambda: [4, 8, 16])
    """PCC segment counts of the PyElastica comparison (midpoint placement)."""
    pyelastica_elements: list[int] = field(default_factory=lambda: [20, 40, 80])
    duration: float = 2.0
    """Simulated time of the step-moment runs [s]: the moment acts for the first half (about 0.7
    of the first period), then the rod vibrates freely."""
    end_moment: float = 1.0
    """Step end moment in units of EI / L (the static bend it gives, rad)."""
    quick: bool = False

    def __post_init__(self):
        require_fields(self)
        for name in ("segments", "dynamic_segments", "pyelastica_elements"):
            values = getattr(self, name)
            if len(values) < 1:
                raise ValueError(f"{name} must hold at least one count")
            for k, n in enumerate(values):
                require_int(f"{name}[{k}]", n, 1 if name != "pyelastica_elements" else 4)
        for k, placement in enumerate(self.placements):
            if placement not in JOINT_PLACEMENTS:
                raise ValueError(
                    f"placements[{k}] must be one of {JOINT_PLACEMENTS}, got {placement!r:.100}"
                )
        require_positive("duration", self.duration)
        require(
            "end_moment",
            self.end_moment,
            lambda x: 0 < abs(x) <= 3,
            "a number in (0, 3] (units of EI / L)",
        )

    @classmethod
    def quick_study(cls) -> "RodStudy":
        return cls(
            segments=[2, 4, 8],
            dynamic_segments=[4, 8],
            pyelastica_elements=[20, 40],
            duration=0.4,
            quick=True,
        )


# ----------------------------------------------------------------------------- statics
def cantilever_errors(
    rod: Rod, case: LoadCase, placement: str, segments: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Tip error |r_pcc - r_elastica| / L of the PCC model's static shape under ``case`` for each
    count of ``segments``; returns (errors, elastica tip [m])."""
    gravity, distributed, tip = load_vectors(rod, case)
    elastica = elastica_cantilever(rod.EI, rod.length, distributed, tip)
    errors = []
    for n in segments:
        model = rod.model(n, placement, gravity)
        q = pcc_static_shape(model, tip)
        errors.append(float(np.linalg.norm(model.tip_position(q) - elastica.tip)) / rod.length)
    return np.array(errors), elastica.tip


def frequency_errors(
    rod: Rod, placement: str, segments: Sequence[int], modes: int = 3
) -> np.ndarray:
    """(n_counts, modes) relative errors of the PCC model's first bending frequencies against
    Euler-Bernoulli's (``cantilever_frequencies``); segment counts below ``modes`` give NaN for
    the modes they lack."""
    reference = cantilever_frequencies(rod.EI, rod.mass_per_length, rod.length, modes)
    out = np.full((len(segments), modes), np.nan)
    for k, n in enumerate(segments):
        available = min(modes, n)
        out[k, :available] = (
            pcc_bending_frequencies(rod.model(n, placement), available) / reference[:available] - 1
        )
    return out


def end_moment_tip(rod: Rod, moment: float) -> np.ndarray:
    """The exact tip position [m] of a rod bent by an end moment [N m] about the base's y axis: a
    circular arc of curvature M / EI."""
    theta = moment * rod.length / rod.EI
    return np.array([(1 - math.cos(theta)) / theta, 0.0, math.sin(theta) / theta]) * rod.length


def pcc_end_moment_error(
    rod: Rod, segments: int, moment: float, placement: str = "midpoint"
) -> float:
    """Static tip error / L of the PCC model under an end moment (each joint turns
    M / (k n / 2))."""
    model = rod.model(segments, placement)
    q = model.default_q()
    q[model.v_index] = moment / model.stiffness[model.v_index]
    return float(np.linalg.norm(model.tip_position(q) - end_moment_tip(rod, moment))) / rod.length


# ----------------------------------------------------------------------------- dynamics
def simulate_pcc_step(
    rod: Rod,
    segments: int,
    moment: float,
    duration: float,
    placement: str = "midpoint",
    log_period: float = 0.01,
    release_time: Optional[float] = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """The PCC model of ``rod`` (no gravity, no damping) from rest, straight, under a step end
    moment [N m] about y at t = 0 (the moment on every v joint), removed at ``release_time`` [s]
    if given (free vibration after it). Integrated by Drake's RK3 at a fixed step of 1 / omega_max
    (the model's highest bending frequency). Returns (times [s], tip positions (T, 3) [m], wall
    time [s])."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from continuum_drake.data.run_recording import AddRunRecorder, closing_recorders
    from continuum_drake.pcc import PccPlant

    model = rod.model(segments, placement)
    builder = DiagramBuilder()
    plant = builder.AddSystem(PccPlant(model))
    tau = np.zeros(model.nq)
    tau[model.v_index] = moment
    if release_time is None:
        source = builder.AddSystem(ConstantVectorSource(tau))
    else:
        end = max(duration, release_time) + 1.0
        source = builder.AddSystem(
            TrajectorySource(
                PiecewisePolynomial.ZeroOrderHold(
                    [0.0, release_time, end], np.stack([tau, 0 * tau, 0 * tau], axis=1)
                )
            )
        )
    builder.Connect(source.get_output_port(), plant.GetInputPort("tau"))
    logger = LogVectorOutput(plant.GetOutputPort("tip_position"), builder, log_period)
    AddRunRecorder(  # inside data.run_recording.recording_runs (a script's --bag)
        builder,
        f"pcc_rod_{segments}segments_{placement}",
        model,
        plant.GetOutputPort("state"),
        {"tip_position": plant.GetOutputPort("tip_position")},
        {"tip_position": ["m"] * 3},
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    step = 1.0 / pcc_bending_frequencies(model, len(model.v_index)).max()
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme="runge_kutta3", use_error_control=False, max_step_size=float(step)
        ),
        simulator,
    )
    simulator.Initialize()
    start = time.perf_counter()
    with closing_recorders(diagram):
        simulator.AdvanceTo(duration)
        wall = time.perf_counter() - start
    log = logger.FindLog(simulator.get_context())
    return log.sample_times(), log.data().T, wall


def pyelastica_time_step(rod: Rod, elements: int) -> float:
    """PyElastica's step for ``rod`` at ``elements`` [s]: half the time an axial wave takes to
    cross one element (PositionVerlet is stable below about that crossing time)."""
    return 0.5 * (rod.length / elements) / math.sqrt(rod.youngs_modulus / rod.density)


def _clamped_rod_with_end_moment(
    simulation: Any, rod: Rod, elements: int, moment: np.ndarray, release: Optional[float] = None
) -> Any:
    """Append to PyElastica's ``simulation`` the Cosserat rod of ``rod`` (``elements`` elements,
    clamped at the origin along +z, shear modulus E / 3) under the end moment ``moment`` (3,
    [N m], fixed in the base frame, removed at ``release`` [s] if given); returns the rod."""
    import elastica as ea

    class EndMoment(ea.NoForces):
        """A moment on the last element, fixed in the base frame."""

        def __init__(self, moment, release):
            super().__init__()
            self.moment = np.asarray(moment, dtype=float)
            self.release = math.inf if release is None else float(release)

        def apply_torques(self, system, time=0.0):
            if time < self.release:
                system.external_torques[:, -1] += system.director_collection[..., -1] @ self.moment

    cosserat = ea.CosseratRod.straight_rod(
        int(elements),
        np.zeros(3),
        np.array([0.0, 0.0, 1.0]),
        np.array([1.0, 0.0, 0.0]),
        rod.length,
        rod.radius,
        rod.density,
        youngs_modulus=rod.youngs_modulus,
        shear_modulus=rod.youngs_modulus / 3.0,
    )
    simulation.append(cosserat)
    simulation.constrain(cosserat).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    simulation.add_forcing_to(cosserat).using(EndMoment, moment=moment, release=release)
    return cosserat


def simulate_pyelastica_step(
    rod: Rod,
    elements: int,
    moment: float,
    duration: float,
    damping: float = 0.0,
    log_period: float = 0.01,
    moment_axis: Sequence[float] = (0, 1, 0),
    release_time: Optional[float] = None,
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """PyElastica's Cosserat rod of ``rod`` (``elements`` elements, clamped at the origin along
    +z) from rest under a step end moment [N m] about ``moment_axis`` (base frame) at t = 0
    (removed at ``release_time`` [s] if given), with PyElastica's ``AnalyticalLinearDamper`` at
    ``damping`` (0: none). PositionVerlet at the largest step at most ``pyelastica_time_step``
    that divides ``log_period``. Returns (times [s], tip positions (T, 3) [m], wall time [s],
    directors (T, 3, 3, elements): each element's rotation, material to base frame)."""
    import elastica as ea

    class Simulation(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass

    every = int(math.ceil(log_period / pyelastica_time_step(rod, elements) - 1e-9))
    dt = log_period / every  # at most pyelastica_time_step, and logging on the log_period grid
    simulation = Simulation()
    cosserat = _clamped_rod_with_end_moment(
        simulation,
        rod,
        elements,
        moment * np.asarray(moment_axis, dtype=float),
        release_time,
    )
    if damping > 0:
        simulation.dampen(cosserat).using(
            ea.AnalyticalLinearDamper, uniform_damping_constant=damping, time_step=dt
        )
    simulation.finalize()
    stepper = ea.PositionVerlet()
    steps = every * int(math.ceil(duration / (dt * every) - 1e-9))  # logged every ``every`` steps
    t = np.float64(0.0)
    times, tips, directors = [], [], []
    wall = 0.0
    for k in range(steps + 1):
        if k % every == 0:
            times.append(float(t))
            tips.append(cosserat.position_collection[:, -1].copy())
            directors.append(np.transpose(cosserat.director_collection, (1, 0, 2)).copy())
        if k == steps:
            break
        start = time.perf_counter()
        t = stepper.step(simulation, t, np.float64(dt))
        wall += time.perf_counter() - start
    return np.array(times), np.array(tips), wall, np.array(directors)


def pyelastica_rod_against_wall(
    rod: Rod,
    elements: int,
    moment: float,
    wall: float,
    stiffness: float = 1.0e4,
    damping: float = 2.0,
    duration: float = 3.0,
) -> dict[str, np.ndarray]:
    """PyElastica's Cosserat rod of ``rod`` (clamped at the origin along +z, ``elements``
    elements) bent towards +x by an end moment [N m] about y onto a frictionless plane at x =
    ``wall`` [m] (normal -x; PyElastica's ``RodPlaneContact``, spring ``stiffness`` [N/m] per
    element, on the element centres at the rod's radius), damped by ``AnalyticalLinearDamper``
    at ``damping`` and run ``duration`` [s] from straight to rest. Returns {"tip" (3) [m],
    "centres" (3, elements) [m] (the element centres), "speed" [m/s] (the largest node speed at
    the end)}."""
    import elastica as ea

    class Simulation(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.Contact):
        pass

    dt = pyelastica_time_step(rod, elements)
    simulation = Simulation()
    cosserat = _clamped_rod_with_end_moment(simulation, rod, elements, np.array([0, moment, 0]))
    plane = ea.Plane(plane_origin=np.array([wall, 0.0, 0.0]), plane_normal=np.array([-1.0, 0, 0]))
    simulation.append(plane)
    simulation.dampen(cosserat).using(
        ea.AnalyticalLinearDamper, uniform_damping_constant=damping, time_step=dt
    )
    simulation.detect_contact_between(cosserat, plane).using(
        ea.RodPlaneContact, k=stiffness, nu=1.0
    )
    simulation.finalize()
    stepper, t = ea.PositionVerlet(), np.float64(0.0)
    for _ in range(int(math.ceil(duration / dt))):
        t = stepper.step(simulation, t, np.float64(dt))
    nodes = cosserat.position_collection
    return {
        "tip": nodes[:, -1].copy(),
        "centres": 0.5 * (nodes[:, 1:] + nodes[:, :-1]),
        "speed": float(np.abs(cosserat.velocity_collection).max()),
    }


def rod_to_pcc_coordinates(model: PccModel, directors: np.ndarray) -> np.ndarray:
    """The midpoint-placement ``model``'s q (T, nq) that matches a rod's shape: joint j turns by
    the rod's rotation from s = j L / n to (j + 1) L / n (segment j's ends), decomposed as
    RotX(u) RotY(v). ``directors`` (T, 3, 3, elements) are the rod's element rotations (material
    to base frame, as ``simulate_pyelastica_step``); the rotation at a segment end is the slerp
    of the two elements beside it (extrapolated half an element at the tip)."""
    from scipy.spatial.transform import Rotation, Slerp

    if model.joint_placement != "midpoint" or model.num_sections != 1 or model.extensible:
        raise ValueError(
            "rod_to_pcc_coordinates needs a one-section, non-extensible midpoint model"
        )
    elements = directors.shape[-1]
    n = model.segments_per_section
    if elements % n:
        raise ValueError(f"the rod's {elements} elements must split evenly into {n} segments")
    per = elements // n
    out = np.zeros((directors.shape[0], model.nq))
    for k, frames in enumerate(directors):
        rotations = Rotation.from_matrix(np.moveaxis(frames, -1, 0))
        ends = [Rotation.identity()]
        for j in range(1, n):
            ends.append(Slerp([0.0, 1.0], rotations[[j * per - 1, j * per]])([0.5])[0])
        last = rotations[elements - 1]
        ends.append(
            last * Rotation.from_rotvec(0.5 * (rotations[elements - 2].inv() * last).as_rotvec())
        )
        for j in range(n):
            R = (ends[j].inv() * ends[j + 1]).as_matrix()
            out[k, model.v_index[j]] = math.asin(max(-1.0, min(1.0, R[0, 2])))
            out[k, model.u_index[j]] = math.atan2(-R[1, 2], R[2, 2])
    return out


__all__ = [
    "pyelastica_rod_against_wall",
    "Rod",
    "SLENDER_ROD",
    "SOFT_ROD",
    "LoadCase",
    "LOAD_CASES",
    "RodStudy",
    "bending_stiffness",
    "cantilever_errors",
    "frequency_errors",
    "end_moment_tip",
    "pcc_end_moment_error",
    "observed_order",
    "simulate_pcc_step",
    "simulate_pyelastica_step",
    "pyelastica_time_step",
    "rod_to_pcc_coordinates",
    "load_vectors",
]
