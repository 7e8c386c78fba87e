"""The Tendril in Drake: SDF model, configurations, springs, endoscope camera, obstacles."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import UniversalJoint

from continuum_drake.params import TENDRIL, TendrilParams
from continuum_drake.search import image_features
from continuum_drake.tendril import (
    Box,
    EndoscopeCamera,
    TendrilScene,
    joint_positions,
    parse_tendril,
    tendril_sdf,
)


@pytest.fixture(scope="module")
def scene():
    return TendrilScene()


def _plant(inertia="excerpt"):
    plant = MultibodyPlant(0.0)
    parse_tendril(plant, TENDRIL, inertia)
    plant.Finalize()
    return plant


def test_sdf_has_the_excerpt_joints_limits_damping_and_masses():
    plant = _plant()
    n = sum(TENDRIL.segments_per_section)
    assert plant.num_positions() == 2 * n
    for k in range(n):
        joint = plant.GetJointByName(f"uj{k}")
        assert isinstance(joint, UniversalJoint)
        np.testing.assert_allclose(joint.position_upper_limits(), [0.314159265] * 2, rtol=1e-8)
        np.testing.assert_allclose(joint.position_lower_limits(), [-0.314159265] * 2, rtol=1e-8)
        assert joint.default_damping() == pytest.approx(0.002)
        body = plant.GetBodyByName(f"element{k}")
        assert body.default_mass() == pytest.approx(TENDRIL.rod_mass + TENDRIL.spacer_mass)


def test_excerpt_and_geometric_inertias_differ_as_documented():
    # Moments about the element's joint: central moments + parallel-axis terms of rod and spacer.
    rod, spacer = TENDRIL.rod_length(0), TENDRIL.spacer_length
    shift = TENDRIL.rod_mass * (rod / 2) ** 2 + TENDRIL.spacer_mass * (rod + spacer / 2) ** 2
    excerpt = _plant("excerpt").GetBodyByName("element0").default_rotational_inertia().get_moments()
    np.testing.assert_allclose(excerpt, [3.6e-4 + 7e-4 + shift] * 2 + [1.9e-5 + 1.3e-3], rtol=1e-12)
    geometric = (
        _plant("geometric").GetBodyByName("element0").default_rotational_inertia().get_moments()
    )
    solid_rod = TENDRIL.rod_mass * (3 * TENDRIL.rod_radius**2 + rod**2) / 12
    solid_spacer = TENDRIL.spacer_mass * (3 * TENDRIL.spacer_radius**2 + spacer**2) / 12
    assert geometric[0] == pytest.approx(solid_rod + solid_spacer + shift, rel=1e-12)
    with pytest.raises(ValueError, match="inertia"):
        tendril_sdf(TENDRIL, "hollow")


def test_joint_positions_spread_the_bend_over_the_section_eq_2_13_2_14():
    q = joint_positions(TENDRIL, np.radians([90, -180]), np.radians([0, 120]))
    u, v = q[0::2], q[1::2]
    np.testing.assert_allclose(v[:5], np.pi / 2 / 5)
    np.testing.assert_allclose(u[:5], 0.0, atol=1e-15)
    np.testing.assert_allclose(u[5:], np.pi / 10 * np.sin(np.radians(120)))
    np.testing.assert_allclose(v[5:], -np.pi / 10 * np.cos(np.radians(120)))
    assert np.all(np.abs(q) <= TENDRIL.joint_limit + 1e-12)
    with pytest.raises(ValueError, match="one per section"):
        joint_positions(TENDRIL, [0.0])


def test_camera_sits_on_the_tip_and_looks_along_the_backbone(scene):
    X = scene.tip_pose(joint_positions(TENDRIL, [0.0, 0.0]))
    np.testing.assert_allclose(X.translation(), [0, 0, 1.001], atol=1e-12)
    np.testing.assert_allclose(X.rotation().col(2), [0, 0, 1], atol=1e-12)
    # Proximal +90 deg in the plane phi = 0: a planar arc of 5 straight elements (closed form).
    X = scene.tip_pose(joint_positions(TENDRIL, np.radians([90, 0])))
    e = TENDRIL.element_length(0)
    headings = np.radians(18) * np.arange(1, 6)
    x, z = e * np.sin(headings).sum(), e * np.cos(headings).sum()
    np.testing.assert_allclose(X.translation(), [x + 0.501, 0.0, z], atol=1e-12)
    np.testing.assert_allclose(X.rotation().col(2), [1, 0, 0], atol=1e-12)
    points = scene.joint_origins(joint_positions(TENDRIL, np.radians([90, 0])))
    assert (
        points.shape == (16, 3)
        and np.allclose(points[0], 0)
        and np.allclose(points[-1], X.translation())
    )
    assert np.allclose(points[5], [x, 0.0, z], atol=1e-12)  # the distal section's first joint


def test_springs_hold_a_configuration_only_with_its_holding_torque(scene):
    q = joint_positions(TENDRIL, np.radians([90, -90]))
    context = scene.context
    scene._set(q)
    tau = scene.diagram.GetInputPort("tau")
    tau.FixValue(context, scene.holding_torque(q))
    xdot = scene.diagram.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(xdot, 0.0, atol=1e-9)
    tau.FixValue(context, np.zeros(2 * scene.num_joints))
    vdot = scene.diagram.EvalTimeDerivatives(context).CopyToVector()[2 * scene.num_joints :]
    positions = scene.plant.GetPositions(scene.plant.GetMyContextFromRoot(context))
    assert vdot @ positions < 0  # the springs pull back towards straight


def test_rendered_goal_segmentation_matches_the_label_image(scene):
    label = scene.goal_label()
    seen = 0
    for bends in ([-90, 90], [0, -90], [90, -180], [0, 0], [-90, -180]):
        rgb, labels = scene.render(joint_positions(TENDRIL, np.radians(bends)))
        _, size, _ = image_features(rgb)
        truth = min(1.0, (labels == label).mean() / 0.1)
        assert size == pytest.approx(truth, abs=0.02 + 0.05 * truth)
        seen += truth > 0
    assert seen == 3
    straight, _ = scene.render(joint_positions(TENDRIL, [0.0, 0.0]))
    assert straight.max() == 0  # the dark, empty world


def test_obstacles_collide_and_render():
    box = Box(size=(0.2, 0.4, 0.05), center=(0.0, 0.0, 1.2))
    scene = TendrilScene(obstacles=[box])
    assert scene.in_collision(joint_positions(TENDRIL, [0.0, 0.0])) is False
    tall = TendrilScene(obstacles=[Box(size=(0.2, 0.4, 0.05), center=(0.0, 0.0, 0.9))])
    assert tall.in_collision(joint_positions(TENDRIL, [0.0, 0.0])) is True
    assert tall.in_collision(joint_positions(TENDRIL, np.radians([90, 0]))) is False
    rgb, _ = scene.render(joint_positions(TENDRIL, [0.0, 0.0]))
    assert rgb.max() > 0  # the box is in front of the straight robot's camera


def test_bad_inputs_name_the_parameter():
    with pytest.raises(ValueError, match="goal"):
        TendrilScene(goal=(0.0, np.nan, 1.0))
    with pytest.raises(ValueError, match="fov_y"):
        EndoscopeCamera(fov_y=4.0)
    with pytest.raises(ValueError, match="Box.size"):
        Box(size=(0.1, 0.0, 0.1), center=(0, 0, 0))
    with pytest.raises(ValueError, match="joint_stiffness"):
        TendrilParams(joint_stiffness=(0.1, -1.0))
