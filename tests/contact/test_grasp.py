"""Whole-arm grasping: the OctArm's grip pressures wrap a cylinder that slides along its
vertical axis, hold it against gravity, and let it slip under a growing pull at the static wrap's
Coulomb bound (mu times the frictionless static wrap's normal force)."""

import numpy as np
import pytest

from continuum_drake.contact import ContactScene, ObstacleConfig
from continuum_drake.contact.grasp import GraspController, GraspParams, curl_circle, grip_pressures
from continuum_drake.contact.grasp_object import GraspObject
from continuum_drake.control.actuator_inputs import MuscleInputs
from continuum_drake.errors import SimulationError
from continuum_drake.experiments.contact import GraspStudy, grasp_setup, run_grasp
from continuum_drake.robot import RobotConfig

MODEL = RobotConfig(segments_per_section=4).model([0.0, 0.0, 0.0], extensible=True)


def test_the_grasp_holds_then_slips_at_the_closed_form():
    run = run_grasp(GraspStudy.quick_study())
    assert run["held_against_gravity"]
    assert run["contact_count"][-1] >= 3
    assert run["slip_time"] is not None
    assert run["holding_force_N"] > run["weight_N"]
    assert run["holding_force_N"] == pytest.approx(run["closed_form_N"], rel=0.2)
    # The dynamic grip presses as the static wrap does.
    assert run["normal_force_held"] == pytest.approx(run["static_normal_force"], rel=0.1)


def test_without_friction_nothing_holds_it():
    run = run_grasp(GraspStudy(friction=1e-3, duration=5.0))
    assert not run["held_against_gravity"]


def test_grip_pressures_bend_the_gripping_sections_only():
    p = grip_pressures(MODEL, GraspParams(sections=[2], moment=[0.5]))
    tau = MuscleInputs(MODEL).force(None, p)
    distal = MODEL.segment_section[np.arange(MODEL.num_segments)] == 2
    assert tau[MODEL.v_index[distal]] == pytest.approx(0.5)
    assert tau[MODEL.v_index[~distal]] == pytest.approx(0.0, abs=1e-9)
    assert np.abs(tau[MODEL.u_index]).max() < 1e-9
    with pytest.raises(ValueError, match="sections"):
        grip_pressures(MODEL, GraspParams(sections=[3], moment=[1.0]))
    with pytest.raises(ValueError, match="one length"):
        GraspParams(sections=[1, 2], moment=[1.0])


def test_the_controller_ramps_from_rest_to_the_grip():
    controller = GraspController(MODEL, GraspParams(close_time=2.0))
    context = controller.CreateDefaultContext()
    port = controller.GetOutputPort("pressures")
    assert port.Eval(context) == pytest.approx(controller.rest)
    context.SetTime(1.0)
    assert port.Eval(context) == pytest.approx(0.5 * (controller.rest + controller.grip))
    context.SetTime(5.0)
    assert port.Eval(context) == pytest.approx(controller.grip)


def test_the_study_checks_its_phases_and_sections():
    with pytest.raises(ValueError, match="phases"):
        GraspStudy(release_time=4.0, pull_start=4.0)
    model, _, _ = grasp_setup(GraspStudy())
    with pytest.raises(ValueError, match="section"):
        curl_circle(model, model.rest_q, 3)


def test_curl_circle_is_exact_for_an_arc():
    q = MODEL.constant_curvature(
        np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.2, 0.0]])[:, :2]
    )
    centre, radius = curl_circle(MODEL, q, 2)
    points = MODEL.backbone_points(q)[8:]
    assert np.linalg.norm(points - centre, axis=1) == pytest.approx(radius, rel=1e-9)
    with pytest.raises(ValueError, match="straight"):
        curl_circle(MODEL, MODEL.default_q(), 2)


def test_the_setup_starts_clear_of_the_straight_arm():
    model, scene, _ = grasp_setup(GraspStudy())
    (cylinder,) = scene.obstacles
    assert cylinder.movable and cylinder.friction == 0.8
    with pytest.raises(ValueError, match="straight arm"):
        grasp_setup(GraspStudy(squeeze=0.1))


def test_grasp_object_steps_and_refuses_bad_input():
    body = GraspObject([0.0, 1.0, 0.0], 0.5, [0.0, -9.81, 0.0], time_step=0.01)
    context = body.CreateDefaultContext()
    body.GetInputPort("contact_force").FixValue(context, [0.0, 0.0, 0.0])
    body.GetInputPort("friction_slope").FixValue(context, [0.0])
    body.GetInputPort("pull").FixValue(context, [0.0])
    state = body.EvalUniquePeriodicDiscreteUpdate(context).value()
    assert state[1] == pytest.approx(-0.0981)
    # A stiff friction slope slows the step's change, never reverses it.
    body.GetInputPort("friction_slope").FixValue(context, [1e6])
    assert -0.0981 < body.EvalUniquePeriodicDiscreteUpdate(context).value()[1] < 0.0
    body.GetInputPort("pull").FixValue(context, [float("nan")])
    with pytest.raises(SimulationError, match="pull"):
        body.EvalUniquePeriodicDiscreteUpdate(context)
    with pytest.raises(ValueError, match="axis"):
        GraspObject([1.0, 1.0, 0.0], 1.0)


def test_a_movable_obstacle_moves_with_its_state():
    from continuum_drake.contact import BodyContact

    scene = ContactScene(
        [ObstacleConfig("o", "sphere", [0.05], position=[0.0, 0.0, 0.7], movable=True)]
    )
    contact = BodyContact(MODEL, scene)
    context = contact.CreateDefaultContext()
    contact.GetInputPort("state").FixValue(
        context, np.concatenate([MODEL.rest_q, 0 * MODEL.rest_q])
    )
    contact.GetInputPort("obstacle_state").FixValue(context, np.zeros(6))
    assert contact.GetOutputPort("contact_count").Eval(context)[0] == 0
    # Moved down onto the tip, it is pushed up (+z) by the robot.
    contact.GetInputPort("obstacle_state").FixValue(context, [0, 0, -0.11, 0, 0, 0])
    assert contact.GetOutputPort("obstacle_forces").Eval(context)[2] > 0
    # Still, the friction's slope is mu f_n / v_s, summed over its contacts.
    touches = contact.contacts(context)
    normal = sum(touch.force @ touch.normal for touch in touches)
    slope = contact.GetOutputPort("obstacle_friction_slope").Eval(context)[0]
    mu, v_s = scene.obstacles[0].friction, scene.params.friction_velocity
    assert slope == pytest.approx(mu * normal / v_s, rel=1e-9)


def test_obstacles_never_touch_each_other():
    from continuum_drake.contact import BodyContact

    ball = ObstacleConfig("ball", "sphere", [0.05], position=[0.3, 0.0, 0.3], movable=True)
    wall = ObstacleConfig("wall", "box", [0.1, 0.1, 0.1], position=[0.3, 0.0, 0.3])
    contact = BodyContact(MODEL, ContactScene([ball, wall]))
    context = contact.CreateDefaultContext()
    contact.GetInputPort("state").FixValue(
        context, np.concatenate([MODEL.rest_q, 0 * MODEL.rest_q])
    )
    contact.GetInputPort("obstacle_state").FixValue(context, np.zeros(6))
    assert contact.contacts(context) == []
    assert np.all(contact.GetOutputPort("obstacle_forces").Eval(context) == 0.0)
