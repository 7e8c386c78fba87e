"""The tendon-driven Tendril against MuJoCo (spatial tendons through sites, tension motors):
static shapes and dynamic responses under the same tensions."""

import numpy as np
import pytest

from continuum_drake.tendons import AddTendril, TendonGeometry, TendrilConfig
from continuum_drake.tendons.statics import MujocoTendonTwin, static_shape, tip_difference

pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def tendril():
    config = TendrilConfig()
    model = config.model()
    return config, model, TendonGeometry(model, config.routing)


def test_static_tip_positions_equal_mujoco(tendril):
    _, model, geometry = tendril
    twin = MujocoTendonTwin(geometry)
    rng = np.random.default_rng(3)
    length = sum(s.length for s in model.sections)
    for _ in range(3):
        tensions = rng.uniform(0, 1.0, geometry.num_tendons)
        ours, theirs = static_shape(geometry, tensions), twin.static_shape(tensions)
        assert np.abs(model.section_bends(ours)).max() > 0.1  # a real bend
        assert tip_difference(model, ours, theirs) < 1e-5 * length
        # MuJoCo's own tip site where the model puts the tip
        np.testing.assert_allclose(
            twin.tip_position(theirs), model.tip_position(theirs), atol=1e-12
        )


def test_dynamic_response_equals_mujoco(tendril):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    config, model, geometry = tendril
    tensions = np.linspace(0.2, 1.0, geometry.num_tendons)
    builder = DiagramBuilder()
    continuous = TendrilConfig(time_step=0.0)
    robot = AddTendril(builder, continuous)
    source = builder.AddSystem(ConstantVectorSource(tensions))
    builder.Connect(source.get_output_port(), robot.command_input())
    log = LogVectorOutput(robot.plant.GetOutputPort("q"), builder, 0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-9)
    simulator.AdvanceTo(1.0)
    ours = log.FindLog(simulator.get_context()).data().T
    times, theirs = MujocoTendonTwin(geometry).simulate(tensions, 1.0, 0.01)
    assert len(theirs) == len(ours)
    assert np.abs(theirs[-1] - model.rest_q).max() > 0.05  # it moved
    assert np.abs(ours - theirs).max() < 1e-3


def test_static_shape_rejects_pushing_tendons(tendril):
    _, _, geometry = tendril
    with pytest.raises(ValueError, match="tensions"):
        static_shape(geometry, -np.ones(geometry.num_tendons))
    with pytest.raises(ValueError, match="tensions"):
        static_shape(geometry, np.ones(2))


def test_the_two_section_tendril_with_four_tendons_equals_mujoco_too():
    from continuum_drake.robot import RobotConfig
    from continuum_drake.tendons import TendonRouting

    config = TendrilConfig(
        robot=RobotConfig(preset="tendril", segments_per_section=3),
        routing=TendonRouting(tendons_per_section=4),
    )
    model = config.model()
    geometry = TendonGeometry(model, config.routing)
    assert model.num_sections == 2 and geometry.num_tendons == 8
    tensions = np.random.default_rng(5).uniform(0, 0.2, geometry.num_tendons)
    ours = static_shape(geometry, tensions)
    theirs = MujocoTendonTwin(geometry).static_shape(tensions)
    assert np.abs(model.section_bends(ours)).max() > 0.1
    assert tip_difference(model, ours, theirs) < 1e-6
