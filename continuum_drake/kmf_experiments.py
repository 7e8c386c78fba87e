"""KMF tracking on the pneumatic OctArm (4.2.5): diagram, paths, runs.

The plant is the extensible 3-section OctArm hanging (gravity along +z of its base), as a
discrete ``PccPlant`` (2 ms); muscle pressures come from the ``PrimitiveIntegrator`` through
pressure regulators (first-order lag) and the [0, p_max] limits; the tip is tracked by an
rendered camera (``perception.add_rendered_camera``: RgbdSensor, RenderEngineVtk, a red
marker on the tip found by hue filtering) or an ``IdealCamera``; the camera frame
``KMF_CAMERA`` puts the dissertation's paths, given in the camera frame, into the arm's workspace.
"""

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import FirstOrderLowPassFilter, LogVectorOutput

from continuum_drake.kmf import (
    IntegratorParams,
    KmfController,
    KmfParams,
    PrimitiveIntegrator,
    mapping_matrix,
    saturate_pressures,
)
from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.perception import KMF_CAMERA, IdealCamera, add_rendered_camera
from continuum_drake.slave import MuscleParams, make_muscle_actuation, make_pressure_saturation, muscle_actuation_map

REGULATOR_TIME_CONSTANT = 0.1
"""First-order lag of the pressure regulators [s] (chosen)."""


def line_path():
    """The 4.2.5 line: 9 points from x = 0.2 to -0.2 m and back (17 goals), camera frame [m]."""
    xs = np.linspace(0.2, -0.2, 9)
    xs = np.concatenate([xs, xs[-2::-1]])
    return np.column_stack([xs, np.full(xs.size, 0.95), np.full(xs.size, -0.85)])


def lemniscate_path(a=0.12, centre_height=0.92, offset=0.03, points=19):
    """A lemniscate of Bernoulli (half-width a [m]) of ``points`` goals (start = end), centred
    at camera height ``centre_height`` [m], in a plane parallel to the arm's local XZ plane and
    ``offset`` [m] from it (camera frame). The dissertation gives neither its size nor its place.
    Its "about 5 cm apart" would need a = 0.17 m; a lemniscate that wide leaves the workspace
    that the 3, 4 and 6 DoF mappings share on this OctArm model (``static_reach_errors``: at
    a = 0.15 m no height keeps every goal within 1.5 cm of a reachable equilibrium for all
    three), so a = 0.12 m (goals 3.5 cm apart), where every goal is within 1.2 cm for each."""
    t = np.linspace(0.0, 2 * np.pi, points)
    x = a * np.cos(t) / (1 + np.sin(t) ** 2)
    y = a * np.sin(t) * np.cos(t) / (1 + np.sin(t) ** 2)
    return np.column_stack([x, centre_height + y, np.full(points, -0.85 + offset)])


def static_reach_errors(mapping, goals, restarts=3, seed=0):
    """Distance [m] from each goal of a path (camera frame) to the nearest static tip position
    the mapping can hold: least squares over the mapping's pressure directions (about the rest
    pressure, saturated and pair-limited like ``PrimitiveIntegrator``), each candidate solved
    for the hanging arm's equilibrium E(q) + G(q) = tau(p). Goals are taken in order, each
    started from the previous goal's solution (and from rest and ``restarts`` random points)."""
    from scipy.optimize import least_squares, root

    from continuum_drake.kinematics import block_tendon_jacobian

    model = PccModel(OCTARM, 2, extensible=True, gravity=(0.0, 0.0, 9.81))
    muscles = MuscleParams()
    D, y0 = muscle_actuation_map(model, muscles)
    limits = IntegratorParams(p_max=muscles.p_max, p_start=muscles.p_rest)
    R = block_tendon_jacobian([s.d for s in OCTARM]) @ mapping_matrix(mapping, len(OCTARM))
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


def primitive_scale(mapping, sections=OCTARM):
    """Per-component primitive size: 1 for extension, 1/d (mean muscle radius) for bending."""
    M = mapping_matrix(mapping, len(sections))
    d = np.mean([s.d for s in sections])
    kind = np.tile([1.0 / d, 1.0 / d, 1.0], len(sections))
    return np.array([kind[np.flatnonzero(M[:, j])[0]] for j in range(M.shape[1])])


@dataclass
class KmfRun:
    """A finished KMF run: logs, controller and summary."""

    mapping: str
    goals: np.ndarray
    times: np.ndarray
    tip: np.ndarray
    goal_index: np.ndarray
    controller: KmfController
    summary: dict = field(default_factory=dict)


def build_kmf_diagram(mapping, goals, params=KmfParams(), leak=0.0, time_step=0.002, camera_noise=0.0,
                      camera="rendered"):
    """The KMF loop. ``leak`` [Pa] is subtracted from the distal section's muscle 1 (4.3.1).
    ``camera`` "rendered" (RgbdSensor + RenderEngineVtk + hue-filtered marker tracking) or
    "ideal" (projection of the true tip)."""
    if camera not in ("rendered", "ideal"):
        raise ValueError(f"camera must be 'rendered' or 'ideal', got {camera!r}")
    model = PccModel(OCTARM, 2, extensible=True, gravity=(0.0, 0.0, 9.81))
    muscles = MuscleParams()
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("octarm", PccPlant(model, time_step=time_step))
    integrator = builder.AddNamedSystem("primitive_integrator", PrimitiveIntegrator(
        OCTARM, mapping, IntegratorParams(p_max=muscles.p_max, p_start=muscles.p_rest)))
    regulators = builder.AddNamedSystem("regulators", FirstOrderLowPassFilter(REGULATOR_TIME_CONSTANT, 9))
    saturation = builder.AddNamedSystem("pressure_saturation", make_pressure_saturation(model, muscles))
    actuation = builder.AddNamedSystem("muscles", make_muscle_actuation(model, muscles))
    if camera == "ideal":
        camera_system = builder.AddNamedSystem("camera", IdealCamera(KMF_CAMERA, noise=camera_noise, seed=params.seed))
        builder.Connect(plant.GetOutputPort("tip_position"), camera_system.GetInputPort("tip_position"))
    else:
        camera_system = add_rendered_camera(builder, model, plant.GetOutputPort("state"), noise=camera_noise,
                                            seed=params.seed)
    controller = builder.AddNamedSystem("kmf", KmfController(
        mapping_matrix(mapping).shape[1], goals, params, scale=primitive_scale(mapping)))
    builder.Connect(controller.GetOutputPort("primitive"), integrator.GetInputPort("primitive"))
    builder.Connect(integrator.GetOutputPort("pressures"), regulators.get_input_port(0))
    if leak:
        from pydrake.systems.primitives import Adder, ConstantVectorSource

        loss = np.zeros(9)
        loss[6] = -leak
        leak_source = builder.AddNamedSystem("leak", ConstantVectorSource(loss))
        add = builder.AddNamedSystem("leaky_muscle", Adder(2, 9))
        builder.Connect(regulators.get_output_port(0), add.get_input_port(0))
        builder.Connect(leak_source.get_output_port(0), add.get_input_port(1))
        builder.Connect(add.get_output_port(0), saturation.get_input_port(0))
    else:
        builder.Connect(regulators.get_output_port(0), saturation.get_input_port(0))
    builder.Connect(saturation.get_output_port(0), actuation.get_input_port(0))
    builder.Connect(actuation.get_output_port(0), plant.GetInputPort("tau"))
    builder.Connect(camera_system.GetOutputPort("measured_position"), controller.GetInputPort("tip_position"))
    tip_log = LogVectorOutput(camera_system.GetOutputPort("measured_position"), builder, 0.1)
    goal_log = LogVectorOutput(controller.GetOutputPort("goal_index"), builder, 0.1)
    diagram = builder.Build()
    return diagram, {"plant": plant, "controller": controller, "regulators": regulators, "tip": tip_log,
                     "goal": goal_log, "model": model}


def run_kmf(mapping="3dof", goals=None, duration=300.0, params=KmfParams(), leak=0.0, camera="rendered"):
    """Run KMF until every goal is reached or ``duration`` [s]; returns a ``KmfRun``."""
    goals = line_path() if goals is None else np.asarray(goals, dtype=float)
    diagram, h = build_kmf_diagram(mapping, goals, params, leak, camera=camera)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    reg = h["regulators"]
    reg.set_initial_output_value(reg.GetMyMutableContextFromRoot(context), np.full(9, MuscleParams().p_rest))
    simulator.Initialize()
    start = time.perf_counter()
    t = 0.0
    controller = h["controller"]
    while t < duration:
        t = min(duration, t + 5.0)
        simulator.AdvanceTo(t)
        goal = controller.GetOutputPort("goal_index").Eval(controller.GetMyContextFromRoot(context))[0]
        if goal >= len(goals):
            break
    wall = time.perf_counter() - start
    log_tip, log_goal = h["tip"].FindLog(context), h["goal"].FindLog(context)
    run = KmfRun(mapping, goals, log_tip.sample_times(), log_tip.data().T, log_goal.data()[0], controller)
    run.summary = summarize_kmf(run, t, wall)
    return run


def summarize_kmf(run, simulated, wall):
    """Goals reached, time after the first goal, explorations, error at each goal."""
    reached = int(run.goal_index.max()) if len(run.goal_index) else 0
    first = run.times[np.argmax(run.goal_index >= 1)] if np.any(run.goal_index >= 1) else None
    done = run.times[np.argmax(run.goal_index >= len(run.goals))] if reached >= len(run.goals) else None
    errors = []
    for g in range(reached):
        k = np.argmax(run.goal_index >= g + 1)
        errors.append(float(np.linalg.norm(run.tip[max(k - 1, 0)] - run.goals[g])))
    return {"goals": len(run.goals), "goals_reached": reached,
            "time_after_first_goal_s": None if (first is None or done is None) else float(done - first),
            "explorations": run.controller.explorations, "memory": len(run.controller.memory),
            "mean_error_at_goal_m": float(np.mean(errors)) if errors else None,
            "simulated_s": float(simulated), "real_time_factor": float(simulated / wall) if wall > 0 else None}
