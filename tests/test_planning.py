"""Sampling-based planning with OMPL on Drake's collision checking, the time parameterisation and
the executed motion on PccPlant."""

import numpy as np
import pytest

from continuum_drake.params import OCTARM, OCTARM_CH3
from continuum_drake.pcc import PccModel
from continuum_drake.planning import (
    PLANNERS,
    CollisionScene,
    Obstacle,
    PlannerConfig,
    PlanningError,
    execute_path,
    plan_path,
    section_to_joint,
    time_parameterize,
)

BALL = Obstacle("sphere", [0.06], [0.0, 0.0, 0.6])
"""A ball over the straight OctArm's tip (0.57 m): bending from -x to +x must go around it."""


@pytest.fixture(scope="module")
def octarm():
    return PccModel(OCTARM, 2, extensible=True)


@pytest.fixture(scope="module")
def scene(octarm):
    return CollisionScene(octarm, [BALL])


def bent(model, v_per_joint):
    q = model.default_q().copy()
    q[model.v_index] = v_per_joint
    return q


@pytest.mark.parametrize("placement", ["base", "midpoint"])
def test_collision_scene_sees_obstacles_and_self_collision(placement):
    octarm = PccModel(OCTARM, 2, extensible=True, joint_placement=placement)
    scene = CollisionScene(octarm, [BALL])
    straight = octarm.default_q()
    assert not scene.is_free(straight) and scene.clearance(straight) < 0  # the tip is in the ball
    assert scene.is_free(bent(octarm, -0.25)) and scene.clearance(bent(octarm, -0.25)) > 0.05
    # A wall whose face is 0.25 m from the straight backbone: clearance 0.25 m minus the radius.
    wall = CollisionScene(octarm, [Obstacle("box", [0.1, 0.6, 1.2], [0.3, 0.0, 0.0])])
    assert wall.clearance(straight) == pytest.approx(0.25 - octarm.segment_radius.max(), abs=1e-9)
    assert not wall.is_free(bent(octarm, 0.15))
    curled = octarm.default_q().copy()
    curled[octarm.u_index] = 1.2  # 7 radians in all: the arm curls into itself
    assert not CollisionScene(octarm).is_free(curled)
    assert CollisionScene(octarm).is_free(bent(octarm, 0.5))  # neighbouring links never collide


@pytest.mark.parametrize("planner", PLANNERS)
def test_every_planner_finds_a_collision_free_path_around_the_bar(octarm, scene, planner):
    start, goal = bent(octarm, -0.25), bent(octarm, 0.25)
    assert scene.is_free(start) and scene.is_free(goal)
    path = plan_path(scene, start, goal, PlannerConfig(planner=planner, seed=3, time_limit=10.0))
    np.testing.assert_allclose(path.joint_waypoints[0], start)
    np.testing.assert_allclose(path.joint_waypoints[-1], goal)
    fine = CollisionScene(octarm, [BALL], edge_step=0.005)
    for a, b in zip(path.joint_waypoints[:-1], path.joint_waypoints[1:]):
        assert fine.edge_is_free(a, b)
    assert len(path.waypoints) <= len(path.raw_waypoints) and path.checks > 0


def test_a_seed_repeats_a_run_and_another_seed_does_not(octarm, scene):
    start, goal = bent(octarm, -0.2), bent(octarm, 0.25)
    config = PlannerConfig(planner="RRT", seed=5, shortcut_iterations=0)
    first, again = plan_path(scene, start, goal, config), plan_path(scene, start, goal, config)
    np.testing.assert_array_equal(first.raw_waypoints, again.raw_waypoints)
    other = plan_path(
        scene, start, goal, PlannerConfig(planner="RRT", seed=6, shortcut_iterations=0)
    )
    assert other.raw_waypoints.shape != first.raw_waypoints.shape or not np.array_equal(
        other.raw_waypoints, first.raw_waypoints
    )


def test_section_space_keeps_every_section_at_constant_curvature(octarm, scene):
    lengths = [s.length for s in octarm.sections]
    start = np.ravel([[0.0, -0.5, s] for s in lengths])
    goal = np.ravel([[0.0, 0.5, s] for s in lengths])
    path = plan_path(scene, start, goal, PlannerConfig(space="section", seed=2))
    n = octarm.segments_per_section
    for q in path.joint_waypoints:
        for i in range(octarm.num_sections):
            joints = range(i * n, (i + 1) * n)
            assert (
                np.ptp(q[octarm.u_index[list(joints)]]) == 0
                and np.ptp(q[octarm.v_index[list(joints)]]) == 0
            )
    np.testing.assert_allclose(path.joint_waypoints[-1], section_to_joint(octarm, goal))


def test_bad_queries_are_named(octarm, scene):
    free = bent(octarm, -0.25)
    with pytest.raises(PlanningError, match="start is in collision"):
        plan_path(scene, octarm.default_q(), free)
    with pytest.raises(PlanningError, match="goal is outside the planning bounds"):
        plan_path(scene, free, bent(octarm, 0.9))
    with pytest.raises(ValueError, match="goal"):
        plan_path(scene, free, [0.0, 1.0])
    with pytest.raises(ValueError, match="planner"):
        PlannerConfig(planner="PRM")
    with pytest.raises(ValueError, match="size"):
        Obstacle("sphere", [0.1, 0.2])


def test_an_unreachable_goal_fails_within_the_time_limit():
    import time

    model = PccModel(OCTARM_CH3, 2)
    # A thin wall through the base's axis from 0.15 m up: bent to -x and to +x are both free,
    # but no motion of the 0.38 m arm gets from one side to the other.
    scene = CollisionScene(model, [Obstacle("box", [0.02, 2.0, 2.0], [0.0, 0.0, 1.15])])
    start, goal = bent(model, -0.35), bent(model, 0.35)
    assert scene.is_free(start) and scene.is_free(goal)
    began = time.perf_counter()
    with pytest.raises(PlanningError, match="found no path in 1 s"):
        plan_path(scene, start, goal, PlannerConfig(time_limit=1.0, max_joint_bend=0.6))
    assert time.perf_counter() - began < 5.0


def test_the_time_parameterisation_respects_its_limits_and_stops_at_waypoints():
    waypoints = np.array([[0.0, 0.0], [0.4, -0.2], [0.4, 0.3]])
    trajectory = time_parameterize(waypoints, velocity_limit=0.5, acceleration_limit=1.0)
    t = np.linspace(trajectory.start_time(), trajectory.end_time(), 2001)
    velocity = np.array([trajectory.EvalDerivative(ti, 1).ravel() for ti in t])
    acceleration = np.array([trajectory.EvalDerivative(ti, 2).ravel() for ti in t])
    assert np.abs(velocity).max() <= 0.5 + 1e-9 and np.abs(acceleration).max() <= 1.0 + 1e-9
    assert np.abs(velocity).max() > 0.45 or np.abs(acceleration).max() > 0.95  # the limit binds
    for k, time in enumerate(trajectory.get_segment_times()):
        np.testing.assert_allclose(trajectory.value(time).ravel(), waypoints[k], atol=1e-12)
    # Between waypoints the motion stays on the straight edge.
    mid = trajectory.value(0.3 * trajectory.get_segment_times()[1]).ravel()
    assert abs(mid[1] / mid[0] - (-0.5)) < 1e-9


def test_the_executed_motion_follows_the_plan_without_contact(octarm, scene):
    start, goal = bent(octarm, -0.2), bent(octarm, 0.2)
    path = plan_path(scene, start, goal, PlannerConfig(seed=4))
    trajectory = time_parameterize(path.joint_waypoints, velocity_limit=0.4, acceleration_limit=1.0)
    run = execute_path(scene, trajectory)
    assert run.collision_free and run.min_clearance > 0
    assert run.tracking_error < 0.06
    np.testing.assert_allclose(run.q[-1], goal, atol=0.01)


@pytest.mark.slow
def test_the_teleoperation_slave_follows_a_plan_around_its_plane_without_touching_it():
    from continuum_drake.experiments.planning_study import slave_follows_plan

    lengths = [s.length for s in OCTARM]
    start = np.ravel([[-0.4, -0.3, s] for s in lengths])
    goal = np.ravel([[0.4, -0.3, s] for s in lengths])
    run = slave_follows_plan(start, goal)
    assert len(run.path.waypoints) >= 3  # the ball on the direct path forced a detour
    assert run.max_contact_force == 0.0  # the plane of experiment 3 was never touched
    assert run.tracking_error < 0.15
    np.testing.assert_allclose(run.measured[-1], goal, atol=0.02)


def test_the_tendril_plans_around_a_box_and_its_own_scene_agrees():
    from continuum_drake.params import TENDRIL
    from continuum_drake.tendril import Box, TendrilScene

    size, centre = (0.2, 0.6, 0.1), (0.0, 0.0, 1.05)  # a slab over the straight Tendril's tip (1 m)
    scene = CollisionScene(TENDRIL, [Obstacle("box", list(size), list(centre))])
    independent = TendrilScene(obstacles=[Box(size, centre)])  # its own SceneGraph query
    assert scene.robot.nq == 2 * sum(TENDRIL.segments_per_section) and scene.model is None
    start, goal = (
        np.array([0.0, -0.9, 0.0, -0.9]),
        np.array([0.0, 0.9, 0.0, 0.9]),
    )  # U, V per section
    q_start, q_goal = section_to_joint(TENDRIL, start), section_to_joint(TENDRIL, goal)
    assert not scene.edge_is_free(q_start, q_goal)  # straight through the slab
    straight = np.zeros(scene.robot.nq)
    assert not scene.is_free(straight) and independent.in_collision(straight)
    path = plan_path(
        scene,
        start,
        goal,
        PlannerConfig(space="section", seed=1, max_joint_bend=TENDRIL.joint_limit),
    )
    for a, b in zip(path.joint_waypoints[:-1], path.joint_waypoints[1:]):
        assert not any(independent.in_collision(q) for q in np.linspace(a, b, 40))
    run = execute_path(
        scene, time_parameterize(path.joint_waypoints, velocity_limit=0.2, acceleration_limit=0.5)
    )
    assert run.collision_free and run.min_clearance > 0 and run.tracking_error < 0.01
    np.testing.assert_allclose(run.q[-1], q_goal, atol=5e-3)


def test_the_tendril_scene_and_the_planning_scene_agree_on_random_configurations():
    from continuum_drake.params import TENDRIL
    from continuum_drake.tendril import Box, TendrilScene

    boxes = [
        ((0.2, 0.6, 0.1), (0.0, 0.0, 1.05)),
        ((0.1, 2.0, 2.0), (0.3, 0.0, 1.0)),
        ((0.1, 0.1, 0.6), (-0.2, 0.1, 0.6)),
    ]
    scene = CollisionScene(TENDRIL, [Obstacle("box", list(s), list(c)) for s, c in boxes])
    independent = TendrilScene(obstacles=[Box(s, c) for s, c in boxes])
    rng = np.random.default_rng(0)
    configurations = rng.uniform(-TENDRIL.joint_limit, TENDRIL.joint_limit, (150, scene.robot.nq))
    free = [scene.is_free(q) for q in configurations]
    assert 30 < sum(free) < 120  # both outcomes are common
    assert free == [not independent.in_collision(q) for q in configurations]


@pytest.mark.parametrize(
    "field, value",
    [
        ("edge_step", 1e-300),
        ("edge_step", 1e300),
        ("time_limit", 1e300),
        ("shortcut_iterations", 10**12),
        ("max_joint_bend", 1e300),
    ],
)
def test_tiny_or_huge_planner_settings_are_refused_by_name(field, value):
    """A 1e-300 edge step would check an edge's states for ever; such settings are refused."""
    with pytest.raises(ValueError, match=field):
        PlannerConfig(**{field: value})


def test_a_trajectory_that_would_last_for_ever_is_refused():
    from continuum_drake.planning import time_parameterize

    waypoints = np.array([[0.0, 0.0], [0.1, 0.2]])
    for name in ("velocity_limit", "acceleration_limit"):
        with pytest.raises(ValueError, match=name):
            time_parameterize(waypoints, **{name: 1e-300})
    assert time_parameterize(waypoints).end_time() < 10.0


def test_capsule_planning_sees_what_body_contact_touches():
    """A ball just beyond the straight tip touches its capsule's rounded end, not its
    cylinder: the capsule scene and ``BodyContact`` agree, the cylinder scene does not."""
    from continuum_drake.contact import BodyContact, ContactScene, ObstacleConfig
    from continuum_drake.pcc import PccModel

    model = PccModel(OCTARM, 2, extensible=True)
    tip = model.tip_position(model.rest_q)
    ball = Obstacle("sphere", [0.05], (tip + [0.0, 0.0, 0.06]).tolist())
    capsules = CollisionScene(model, [ball], collision="capsule")
    cylinders = CollisionScene(model, [ball])
    contact = BodyContact(
        model, ContactScene([ObstacleConfig("ball", "sphere", [0.05], position=ball.position)])
    )
    context = contact.CreateDefaultContext()
    contact.GetInputPort("state").FixValue(
        context, np.concatenate([model.rest_q, 0 * model.rest_q])
    )
    assert len(contact.contacts(context)) == 1
    assert not capsules.is_free(model.rest_q)
    assert cylinders.is_free(model.rest_q)
    # Straight and alone, the capsules' overlapping ends are filtered as BodyContact filters them.
    assert CollisionScene(model, [], collision="capsule").is_free(model.rest_q)
    with pytest.raises(ValueError, match="collision"):
        CollisionScene(model, [], collision="mesh")
