"""KMF (Ch. 4.2): memory prediction, primitive integration, mappings, camera, a short run."""

import numpy as np
import pytest

from continuum_drake.experiments.kmf_tracking import line_path, run_kmf
from continuum_drake.kinematics import tendon_jacobian
from continuum_drake.kmf import (
    IntegratorParams,
    KmfController,
    KmfMemory,
    PrimitiveIntegrator,
    mapping_matrix,
)
from continuum_drake.kmf.loop import primitive_scale
from continuum_drake.params import OCTARM
from continuum_drake.perception import KMF_CAMERA, IdealCamera


def test_prediction_is_exact_for_a_locally_affine_plant():
    """The first-row reading of eq. 4.13-4.14: weights sum to one, so an affine plant
    displacement = J tau + c is inverted exactly (the printed first-column reading is not)."""
    rng = np.random.default_rng(0)
    J = rng.standard_normal((3, 4)) * 0.01
    c = np.array([0.002, -0.001, 0.003])  # drift that every primitive shares
    memory = KmfMemory(4)
    start = np.array([0.1, 0.9, -0.8])
    for _ in range(20):
        tau = rng.uniform(-1, 1, 4)
        memory.add(start + rng.normal(0, 0.005, 3), tau, J @ tau + c)
    desired = np.array([0.01, -0.005, 0.004])
    tau_hat = memory.predict(start, desired, k=10)
    np.testing.assert_allclose(J @ tau_hat + c, desired, atol=1e-10)


def test_prediction_is_exact_in_a_five_dimensional_task():
    """A task of the tip (3) and where a target sits in its view (2): the same inversion."""
    rng = np.random.default_rng(1)
    J = rng.standard_normal((5, 6)) * 0.01
    c = rng.normal(0, 0.001, 5)
    memory = KmfMemory(6, dimension=5)
    start = np.array([0.1, 0.9, -0.8, 0.02, -0.01])
    for _ in range(30):
        tau = rng.uniform(-1, 1, 6)
        memory.add(start + rng.normal(0, 0.005, 5), tau, J @ tau + c)
    desired = np.array([0.01, -0.005, 0.004, -0.02, 0.01])
    np.testing.assert_allclose(J @ memory.predict(start, desired, k=12) + c, desired, atol=1e-10)
    with pytest.raises(ValueError, match="position"):
        memory.predict(np.zeros(3), desired)


def test_memory_validation_and_forgetting():
    memory = KmfMemory(2)
    with pytest.raises(ValueError, match="empty"):
        memory.predict(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="primitive"):
        memory.add(np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        memory.add(np.zeros(3), [np.nan, 0.0], np.zeros(3))
    for i in range(5):
        memory.add([0.01 * i, 0, 0], [1.0, 0.0], [0.01, 0, 0])
    memory.forget_mispredicting(np.zeros(3), 2)
    assert sorted(memory._trust)[:2] == [0.5, 0.5] and len(memory) == 5


def test_mappings():
    assert mapping_matrix("3dof").shape == (9, 3)
    assert mapping_matrix("4dof").shape == (9, 4)
    assert mapping_matrix("6dof").shape == (9, 6)
    np.testing.assert_array_equal(mapping_matrix("4dof")[:6, :2], np.tile(np.eye(3)[:, :2], (2, 1)))
    assert np.all(mapping_matrix("6dof")[2::3] == 0)  # no extension
    with pytest.raises(ValueError, match="mapping"):
        mapping_matrix("5dof")
    d = np.mean([s.d for s in OCTARM])
    np.testing.assert_allclose(primitive_scale("3dof"), [1 / d, 1 / d, 1.0])


def integrator_step(integrator, context, n=1):
    for _ in range(n):
        context.SetDiscreteState(integrator.EvalUniquePeriodicDiscreteUpdate(context).Clone())
    return integrator.GetOutputPort("pressures").Eval(context).reshape(3, 3)


def test_primitive_integrator_follows_eq_4_21_to_4_23():
    params = IntegratorParams(p_start=0.275e6, max_pair_difference=0.05e6)
    integrator = PrimitiveIntegrator(OCTARM, "3dof", params, rate=100.0)
    context = integrator.CreateDefaultContext()
    integrator.GetInputPort("primitive").FixValue(context, [0.0, 0.0, 1e4])  # tau_s only
    p = integrator_step(integrator, context, 10)  # 0.1 s
    np.testing.assert_allclose(p, 0.275e6 + 1e3)
    integrator.GetInputPort("primitive").FixValue(context, [1e5, 0.0, 0.0])  # tau_u
    p2 = integrator_step(integrator, context, 1)
    for i, sec in enumerate(OCTARM):
        np.testing.assert_allclose(
            p2[i] - p[i], 0.01 * tendon_jacobian(sec.d)[:, 0] * 1e5, atol=1e-6
        )
    p3 = integrator_step(integrator, context, 200)
    assert np.all(np.abs(p3[:, 1] - p3[:, 2]) <= 0.05e6 + 1e-6)  # dynamic saturation
    assert p3.max() <= params.p_max and p3.min() >= params.p_min
    integrator.GetInputPort("primitive").FixValue(context, [np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="'primitive'"):
        integrator_step(integrator, context)


def test_ideal_camera_frame_and_out_of_view():
    camera = IdealCamera(KMF_CAMERA, max_range=3.0)
    goal = line_path()[0]
    np.testing.assert_allclose(camera.measure(KMF_CAMERA.multiply(goal)), goal, atol=1e-12)
    assert np.all(np.isnan(camera.measure([10.0, 0.0, 0.0])))
    np.testing.assert_allclose(KMF_CAMERA.multiply(goal), [0.2, 0.0, 0.5], atol=1e-12)


def test_controller_holds_still_without_a_measurement():
    controller = KmfController(3, line_path())
    context = controller.CreateDefaultContext()
    controller.GetInputPort("tip_position").FixValue(context, [np.nan] * 3)
    state = controller.AllocateDiscreteVariables()
    from pydrake.systems.analysis import Simulator

    Simulator(controller, context).AdvanceTo(3.5)
    np.testing.assert_array_equal(controller.GetOutputPort("primitive").Eval(context), 0.0)
    assert len(controller.memory(context)) == 0 and state is not None


def test_rendered_camera_finds_the_marker_where_the_ideal_camera_says():
    from pydrake.systems.framework import DiagramBuilder

    from continuum_drake.pcc import PccModel, PccPlant
    from continuum_drake.perception import add_rendered_camera

    model = PccModel(OCTARM, 2, extensible=True)
    builder = DiagramBuilder()
    plant = builder.AddSystem(PccPlant(model, time_step=0.002))
    tracker = add_rendered_camera(builder, model, plant.GetOutputPort("state"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    sensor = diagram.GetSubsystemByName("rgbd_sensor")
    ideal = IdealCamera(KMF_CAMERA)
    bent = model.default_q()
    bent[model.v_index] = 0.15
    bent[model.u_index] = -0.05
    for q in (model.default_q(), bent):
        plant.set_configuration(pc, q)
        sc = sensor.GetMyContextFromRoot(context)
        rgba = np.array(sensor.color_image_output_port().Eval(sc).data, copy=False)
        depth = np.array(sensor.depth_image_32F_output_port().Eval(sc).data, copy=False)[:, :, 0]
        measured = tracker.locate(rgba, depth)
        assert np.linalg.norm(measured - ideal.measure(model.tip_position(q))) < 0.01
    assert np.all(np.isnan(tracker.locate(np.zeros_like(rgba), depth)))  # no marker in view


def test_three_dof_kmf_reaches_the_first_goals_of_the_line():
    run = run_kmf("3dof", goals=line_path()[:3], duration=90.0, camera="ideal")
    s = run.summary
    assert s["goals_reached"] == 3
    assert s["mean_error_at_goal_m"] < 0.02
    assert s["explorations"] >= 12 and s["memory"] > s["explorations"]


def test_lemniscate_goals_are_statically_reachable():
    from continuum_drake.experiments.kmf_tracking import lemniscate_path, static_reach_errors

    goals = lemniscate_path()
    spacing = np.linalg.norm(np.diff(goals, axis=0), axis=1)
    assert np.allclose(goals[0], goals[-1]) and 0.025 < spacing.mean() < 0.045
    for mapping, worst in (("3dof", 0.0125), ("6dof", 0.005)):
        assert static_reach_errors(mapping, goals).max() < worst, mapping
    # The wider lemniscate leaves the 3 DoF workspace at its upper lobes.
    assert static_reach_errors("3dof", lemniscate_path(a=0.15, centre_height=0.94)).max() > 0.03


def test_kmf_drives_the_robot_its_configuration_chooses():
    from continuum_drake.kmf import KmfConfig, MakeKmfDiagram
    from continuum_drake.robot import RobotConfig

    finer = MakeKmfDiagram(
        KmfConfig(
            goals=[[0.0, 0.0, 0.9]], camera="ideal", robot=RobotConfig(segments_per_section=3)
        )
    )
    model = finer.GetSubsystemByName("octarm").model
    assert model.segments_per_section == 3 and model.num_sections == 3
    two = MakeKmfDiagram(
        KmfConfig(
            mapping="6dof",
            goals=[[0.0, 0.0, 0.9]],
            camera="ideal",
            robot=RobotConfig(num_sections=2),
        )
    )
    assert two.GetOutputPort("pressures").size() == 6 and two.GetOutputPort("primitive").size() == 4
    with pytest.raises(ValueError, match="num_sections"):
        KmfConfig(mapping="4dof", robot=RobotConfig(num_sections=1))
