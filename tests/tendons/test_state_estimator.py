"""TendonStateEstimator: the Tendril's state from its load cells and encoders."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from continuum_drake.errors import SimulationError
from continuum_drake.simulation import run_diagram
from continuum_drake.tendons import (
    AddTendril,
    AddTendrilSlave,
    TendonGeometry,
    TendrilConfig,
    holding_tensions,
)
from continuum_drake.tendons.state_estimator import TendonStateEstimator


def _estimator_on(builder, robot, config):
    estimator = builder.AddSystem(TendonStateEstimator(robot.model, config.routing))
    for name in ("tensions", "motor_positions"):
        builder.Connect(robot.actuation.GetOutputPort(name), estimator.GetInputPort(name))
    return estimator


@pytest.mark.parametrize(
    "bends", [[0.4, -0.2, 0.3, 0.5, -0.6, 0.1], [0.0, 0.9, -0.7, 0.0, 0.2, -1.1]]
)
def test_a_held_bend_is_read_back_from_the_tendons(bends):
    """The plant held at constant-curvature bends by their holding tensions: the estimate's
    bends equal the plant's own section bends, and its rates are zero."""
    config = TendrilConfig()
    builder = DiagramBuilder()
    robot = AddTendril(builder, config)
    q = robot.model.constant_curvature(np.array(bends))
    tensions, _ = holding_tensions(TendonGeometry(robot.model, config.routing), q, 0.5)
    source = builder.AddSystem(ConstantVectorSource(tensions))
    builder.Connect(source.get_output_port(), robot.command_input())
    estimator = _estimator_on(builder, robot, config)
    diagram = builder.Build()
    run = run_diagram(
        diagram,
        0.5,
        set_initial=lambda d, c: robot.plant.set_configuration(
            robot.plant.GetMyMutableContextFromRoot(c), q
        ),
    )
    context = run.simulator.get_context()
    truth = robot.plant.GetOutputPort("section_bends").Eval(
        robot.plant.GetMyContextFromRoot(context)
    )
    estimate = estimator.GetMyContextFromRoot(context)
    np.testing.assert_allclose(estimator.GetOutputPort("bends").Eval(estimate), truth, atol=1e-6)
    state = estimator.GetOutputPort("state").Eval(estimate)
    np.testing.assert_allclose(state[robot.model.nq :], 0.0, atol=1e-6)


def test_a_moving_tendril_is_tracked_to_its_section_bends():
    """Driven round a sweep by its TendonController, the estimate's bends stay within 0.02 rad
    of the plant's section bends (the mean bend of each section), its rate within 0.3 rad/s."""
    config = TendrilConfig()
    builder = DiagramBuilder()
    robot = AddTendrilSlave(builder, config)
    times = np.linspace(0.0, 3.0, 301)
    command = np.stack([0.5 * np.sin(2 * np.pi * 0.5 * times + k) for k in range(6)])
    source = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.CubicShapePreserving(times, command))
    )
    builder.Connect(source.get_output_port(), robot.command_input())
    estimator = _estimator_on(builder, robot, config)
    truth = LogVectorOutput(robot.plant.GetOutputPort("section_bends"), builder, 0.004)
    state = LogVectorOutput(robot.plant.GetOutputPort("state"), builder, 0.004)
    bends = LogVectorOutput(estimator.GetOutputPort("bends"), builder, 0.004)
    estimated = LogVectorOutput(estimator.GetOutputPort("state"), builder, 0.004)
    run = run_diagram(builder.Build(), 3.0)
    context = run.simulator.get_context()
    late = truth.FindLog(context).sample_times() > 0.5
    true_bends = truth.FindLog(context).data().T[late]
    # The estimator reads the sample taken at the same instant: compare one sample later.
    error = bends.FindLog(context).data().T[late][1:] - true_bends[:-1]
    assert np.abs(error).max() < 0.02
    nq = robot.model.nq
    bend_map = robot.model.bend_map
    true_rate = state.FindLog(context).data().T[late][:, nq:] @ bend_map.T
    rate = estimated.FindLog(context).data().T[late][:, nq:] @ bend_map.T
    assert np.sqrt(np.mean((rate - true_rate) ** 2)) < 0.3


def test_bad_input_is_named():
    config = TendrilConfig()
    from continuum_drake.params import OCTARM
    from continuum_drake.pcc import PccModel

    with pytest.raises(ValueError, match="inextensible"):
        TendonStateEstimator(PccModel(OCTARM, 2, extensible=True), config.routing)
    estimator = TendonStateEstimator(config.model(), config.routing)
    context = estimator.CreateDefaultContext()
    nt = estimator.GetInputPort("tensions").size()
    estimator.GetInputPort("tensions").FixValue(context, np.full(nt, np.nan))
    estimator.GetInputPort("motor_positions").FixValue(context, np.zeros(nt))
    from pydrake.systems.analysis import Simulator

    with pytest.raises(SimulationError, match="tensions"):
        Simulator(estimator, context).AdvanceTo(0.01)
