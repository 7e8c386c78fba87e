"""The tendon-driven Tendril slave: it reaches commanded bends under either control mode, and
its controller reads only the tendons' sensors."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from continuum_drake.tendons import AddTendrilSlave, TendrilConfig
from continuum_drake.tendons.controller import TendonControllerParams

COMMAND = np.array([0.6, 0.0, 0.0, 0.8, -0.5, 0.3])
"""Section bends (U, V per section) [rad]: the proximal in one plane, the others out of it."""


def _slave(config, log=False):
    builder = DiagramBuilder()
    robot = AddTendrilSlave(builder, config)
    source = builder.AddSystem(ConstantVectorSource(COMMAND))
    builder.Connect(source.get_output_port(), robot.command_input())
    if log:
        port = robot.controller.get_output_port(0)
        robot = (robot, LogVectorOutput(port, builder, 1.0 / config.controller.rate))
    return robot, builder.Build()


@pytest.mark.parametrize("control, tolerance", [("tension", 0.05), ("displacement", 0.03)])
def test_the_slave_reaches_commanded_bends(control, tolerance):
    config = TendrilConfig(control=control)
    (robot, commands), diagram = _slave(config, log=True)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(10.0)
    output = commands.FindLog(simulator.get_context()).data()
    p = config.controller
    if control == "tension":  # within [pretension, max_tension] at every update
        assert output.min() >= p.pretension - 1e-12 and output.max() <= p.max_tension + 1e-12
    else:  # no motor faster than max_motor_speed
        steps = np.abs(np.diff(output, axis=1)).max()
        assert 0 < steps <= p.max_motor_speed / p.rate + 1e-12
    context = robot.plant.GetMyContextFromRoot(simulator.get_context())
    bends = robot.plant.GetOutputPort("section_bends").Eval(context)
    assert np.abs(bends - COMMAND).max() < tolerance
    tensions = robot.actuation.GetOutputPort("tensions").Eval(
        robot.actuation.GetMyContextFromRoot(simulator.get_context())
    )
    assert tensions.min() >= 0.0


def test_without_feedback_tension_control_rings():
    """The backbone is lightly damped: the statics alone leave it swinging after 10 s, the
    feedback damps it (what kp and kd are for)."""
    params = TendonControllerParams(kp=0.0, kd=0.0)
    robot, diagram = _slave(TendrilConfig(controller=params))
    simulator = Simulator(diagram)
    simulator.AdvanceTo(10.0)
    context = robot.plant.GetMyContextFromRoot(simulator.get_context())
    bends = robot.plant.GetOutputPort("section_bends").Eval(context)
    assert np.abs(bends - COMMAND).max() > 0.1


def test_the_controller_reads_only_the_tendons_sensors():
    robot, diagram = _slave(TendrilConfig())
    feeds = {
        (sink.get_name(), sink.get_input_port(i).get_name()): (
            source.get_name(),
            source.get_output_port(o).get_name(),
        )
        for (sink, i), (source, o) in diagram.connection_map().items()
    }
    assert feeds[("tendril_controller", "tensions")] == ("tendons", "tensions")
    assert feeds[("tendril_controller", "motor_positions")] == ("tendons", "motor_positions")
    assert feeds[("tendons", "tensions")] == ("tendril_controller", "tensions")
    assert diagram.ToAutoDiffXd() is not None


def test_bad_configuration_is_named():
    for kwargs, name in (
        ({"control": "pressure"}, "control"),
        ({"time_step": -1.0}, "time_step"),
        ({"gravity": [0.0, 1.0]}, "gravity"),
    ):
        with pytest.raises(ValueError, match=name):
            TendrilConfig(**kwargs)
    with pytest.raises(ValueError, match="pretension"):
        TendonControllerParams(pretension=50.0, max_tension=40.0)
