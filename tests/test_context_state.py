"""State lives in the Context: a second Simulator on the same diagram, one on its Clone(), and
two Simulators advanced in turns all give the result of the first (KMF controller, estimator)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    AffineSystem,
    ConstantVectorSource,
    LogVectorOutput,
)

from continuum_drake.estimator import MinimumEnergyEstimator
from continuum_drake.kinematics import block_tendon_jacobian
from continuum_drake.kmf import (
    IntegratorParams,
    KmfController,
    KmfParams,
    PrimitiveIntegrator,
)
from continuum_drake.params import HANGING, OCTARM, OCTARM_CH3, P_MAX, P_REST
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.perception import KMF_CAMERA

KMF_DURATION = 20.0
"""Simulated seconds per KMF run: the first goal (the start) at once, then some 16 primitives,
explored and predicted, towards the second."""


def _affine(D, y0):
    """y = D u + y0 as Drake's (C++, clonable) AffineSystem without state."""
    D = np.asarray(D, dtype=float)
    return AffineSystem(
        np.zeros((0, 0)),
        np.zeros((0, D.shape[1])),
        np.zeros(0),
        np.zeros((D.shape[0], 0)),
        D,
        np.asarray(y0, dtype=float),
    )


def _muscle_actuation(model):
    """Pressures (3N) [Pa] -> generalized forces: tau = S J^T c (p - p_rest), each section's
    (U, V) torque on all its u (v) joints and its axial force on its arc length."""
    S = np.zeros((model.nq, 3 * model.num_sections))
    n = model.segments_per_section
    for i in range(model.num_sections):
        for j in range(i * n, (i + 1) * n):
            S[model.u_index[j], 3 * i], S[model.v_index[j], 3 * i + 1] = 1.0, 1.0
        S[model.s_index[i], 3 * i + 2] = 1.0
    force_per_pressure = np.repeat(np.array([60.0, 40.0, 25.0]) / (P_MAX - P_REST), 3)
    D = S @ block_tendon_jacobian([sec.d for sec in model.sections]).T * force_per_pressure
    return _affine(D, -D @ np.full(3 * model.num_sections, P_REST))


def kmf_diagram():
    """PccPlant -> camera (the ideal camera's projection, as an AffineSystem) -> KmfController ->
    PrimitiveIntegrator -> muscles -> PccPlant; goals a few cm from the hanging tip."""
    model = PccModel(OCTARM, 2, extensible=True, gravity=HANGING)
    X_CB = KMF_CAMERA.inverse()
    tip = X_CB.multiply(model.tip_position(model.default_q()))
    goals = tip + np.array([[0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.03, 0.03, 0.0]])
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("octarm", PccPlant(model, time_step=0.002))
    camera = builder.AddNamedSystem("camera", _affine(X_CB.rotation().matrix(), X_CB.translation()))
    controller = builder.AddNamedSystem(
        "kmf",
        KmfController(
            3,
            goals,
            KmfParams(explore_primitives=0, seed=3),
            scale=np.array([1 / 0.02, 1 / 0.02, 1.0]),
        ),
    )
    integrator = builder.AddNamedSystem(
        "integrator",
        PrimitiveIntegrator(OCTARM, "3dof", IntegratorParams(p_max=P_MAX, p_start=P_REST)),
    )
    muscles = builder.AddNamedSystem("muscles", _muscle_actuation(model))
    builder.Connect(plant.GetOutputPort("tip_position"), camera.get_input_port())
    builder.Connect(camera.get_output_port(), controller.GetInputPort("tip_position"))
    builder.Connect(controller.GetOutputPort("primitive"), integrator.GetInputPort("primitive"))
    builder.Connect(integrator.GetOutputPort("pressures"), muscles.get_input_port())
    builder.Connect(muscles.get_output_port(), plant.GetInputPort("tau"))
    return builder.Build()


def kmf_snapshot(diagram, context):
    """Everything a KMF run leaves in ``context``."""
    kmf, plant = diagram.GetSubsystemByName("kmf"), diagram.GetSubsystemByName("octarm")
    kc = kmf.GetMyContextFromRoot(context)
    memory = kmf.memory(kc)
    return {
        "time": context.get_time(),
        "goal_index": kmf.GetOutputPort("goal_index").Eval(kc)[0],
        "primitive": kmf.GetOutputPort("primitive").Eval(kc).copy(),
        "memory_size": len(memory),
        "memory": np.hstack(
            [memory.starts, memory.primitives, memory.displacements, memory.trust[:, None]]
        ),
        "explorations": kmf.explorations(kc),
        "explored": [entry[4] for entry in kmf.log(kc)],
        "log_primitives": np.array([entry[3] for entry in kmf.log(kc)]),
        "rng_state": kmf.state(kc).rng_state,
        "plant_state": plant.GetOutputPort("state")
        .Eval(plant.GetMyContextFromRoot(context))
        .copy(),
    }


def assert_same(a, b):
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        else:
            assert a[key] == b[key], key


def run(diagram, duration):
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    return simulator


@pytest.fixture(scope="module")
def kmf():
    """The diagram and the snapshot of its first run."""
    diagram = kmf_diagram()
    return diagram, kmf_snapshot(diagram, run(diagram, KMF_DURATION).get_context())


def test_kmf_run_exercises_memory_rng_and_goals(kmf):
    _, first = kmf
    assert first["explorations"] >= 4 and first["memory_size"] >= len(first["explored"]) - 1
    assert not all(first["explored"])  # the memory predicted primitives, too
    assert first["goal_index"] >= 1
    fresh = KmfController(3, np.zeros((1, 3)), KmfParams(seed=3))
    assert fresh.state(fresh.CreateDefaultContext()).rng_state != first["rng_state"]


def test_kmf_second_simulator_on_the_same_diagram_repeats_the_first(kmf):
    diagram, first = kmf
    assert_same(kmf_snapshot(diagram, run(diagram, KMF_DURATION).get_context()), first)


def test_kmf_simulator_on_a_clone_repeats_the_first(kmf):
    diagram, first = kmf
    clone = diagram.Clone()
    assert_same(kmf_snapshot(clone, run(clone, KMF_DURATION).get_context()), first)


def test_kmf_interleaved_simulators_do_not_interfere(kmf):
    diagram, first = kmf
    a, b = Simulator(diagram), Simulator(diagram)
    a.AdvanceTo(KMF_DURATION / 2)
    b.AdvanceTo(KMF_DURATION / 2)
    assert_same(kmf_snapshot(diagram, a.get_context()), kmf_snapshot(diagram, b.get_context()))
    a.AdvanceTo(KMF_DURATION)
    assert_same(kmf_snapshot(diagram, a.get_context()), first)
    b.AdvanceTo(KMF_DURATION)
    assert_same(kmf_snapshot(diagram, b.get_context()), first)


def test_kmf_memory_accessor_hands_out_a_copy(kmf):
    diagram, _ = kmf
    context = run(diagram, 12.0).get_context()
    kmf_system = diagram.GetSubsystemByName("kmf")
    kc = kmf_system.GetMyContextFromRoot(context)
    mine = kmf_system.memory(kc)
    size, trust = len(mine), mine.trust.copy()
    mine.add(np.zeros(3), np.zeros(3), np.zeros(3))
    mine.forget_mispredicting(np.zeros(3), 12)
    assert len(mine) == size + 1 and len(kmf_system.memory(kc)) == size
    np.testing.assert_array_equal(kmf_system.memory(kc).trust, trust)
    with pytest.raises(ValueError):
        kmf_system.state(kc).primitive[0] = 1.0  # read-only


# ---------------------------------------------------------------- estimator
ESTIMATOR_DURATION = 1.0


def estimator_diagram():
    """A hanging 2-section arm moving under constant joint torques, its section bends estimated
    every step and the estimate logged every 20 ms."""
    model = PccModel(OCTARM_CH3)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", PccPlant(model, time_step=0.002))
    tau = np.zeros(model.nq)
    tau[model.u_index], tau[model.v_index] = 0.4, -0.3
    source = builder.AddNamedSystem("tau", ConstantVectorSource(tau))
    estimator = builder.AddNamedSystem("estimator", MinimumEnergyEstimator(model, "joint"))
    builder.Connect(source.get_output_port(), plant.GetInputPort("tau"))
    builder.Connect(plant.GetOutputPort("section_bends"), estimator.GetInputPort("section_bends"))
    logger = LogVectorOutput(estimator.GetOutputPort("q_estimate"), builder, 0.02)
    logger.set_name("estimate_log")
    LogVectorOutput(estimator.GetOutputPort("converged"), builder, 0.02).set_name("converged_log")
    return builder.Build()


def estimator_snapshot(diagram, context):
    log = diagram.GetSubsystemByName("estimate_log").FindLog(context)
    converged = diagram.GetSubsystemByName("converged_log").FindLog(context)
    return {
        "times": log.sample_times().copy(),
        "q": log.data().copy(),
        "converged": converged.data().copy(),
    }


@pytest.fixture(scope="module")
def estimator():
    diagram = estimator_diagram()
    return diagram, estimator_snapshot(diagram, run(diagram, ESTIMATOR_DURATION).get_context())


def test_estimator_output_is_the_cold_solve_of_the_measurement(estimator):
    diagram, first = estimator
    assert first["q"].shape[1] == 51 and np.all(first["converged"] == 1.0)
    system, plant = diagram.GetSubsystemByName("estimator"), diagram.GetSubsystemByName("plant")
    context = run(diagram, 0.5).get_context()
    bends = plant.GetOutputPort("section_bends").Eval(plant.GetMyContextFromRoot(context))
    np.testing.assert_array_equal(
        system.GetOutputPort("q_estimate").Eval(system.GetMyContextFromRoot(context)),
        system.estimator.estimate(bends)[0],
    )


def test_estimator_second_simulator_and_clone_repeat_the_first(estimator):
    diagram, first = estimator
    assert_same(estimator_snapshot(diagram, run(diagram, ESTIMATOR_DURATION).get_context()), first)
    clone = diagram.Clone()
    assert_same(estimator_snapshot(clone, run(clone, ESTIMATOR_DURATION).get_context()), first)


def test_estimator_interleaved_simulators_do_not_interfere(estimator):
    diagram, first = estimator
    a, b = Simulator(diagram), Simulator(diagram)
    for t in (0.3, 0.6, ESTIMATOR_DURATION):
        a.AdvanceTo(t)
        b.AdvanceTo(t)
    assert_same(estimator_snapshot(diagram, a.get_context()), first)
    assert_same(estimator_snapshot(diagram, b.get_context()), first)


def test_estimator_outputs_share_one_solve_per_measurement():
    model = PccModel(OCTARM_CH3)
    system = MinimumEnergyEstimator(model, "joint")
    calls = []
    solve = system.estimator.estimate
    system.estimator.estimate = lambda bends, warm_start=None: (
        calls.append(1) or solve(bends, warm_start)
    )
    context = system.CreateDefaultContext()
    port = system.GetInputPort("section_bends")
    port.FixValue(context, [0.3, -0.2, 0.5, 0.7])
    q = system.GetOutputPort("q_estimate").Eval(context)
    assert system.GetOutputPort("converged").Eval(context)[0] == 1.0
    system.GetOutputPort("q_estimate").Eval(context)
    assert len(calls) == 1
    port.FixValue(context, [0.3, -0.2, 0.5, 0.6])
    assert system.GetOutputPort("converged").Eval(context)[0] == 1.0
    assert len(calls) == 2 and not np.array_equal(
        system.GetOutputPort("q_estimate").Eval(context), q
    )
    other = system.CreateDefaultContext()  # a second context solves for itself
    system.GetInputPort("section_bends").FixValue(other, [0.3, -0.2, 0.5, 0.7])
    np.testing.assert_array_equal(system.GetOutputPort("q_estimate").Eval(other), q)
    assert len(calls) == 3
