"""The Tendril's KMF inspection parts: the primitive integrator on the motors, the view, the
points (each has a centred view), the configuration."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from continuum_drake.errors import SimulationError
from continuum_drake.kmf.tendril_inspection import (
    InspectionPoint,
    InspectionView,
    TendonPrimitiveIntegrator,
    TendrilInspectionConfig,
    inspection_points,
)
from continuum_drake.tendons import TendonGeometry, TendrilConfig

CONFIG = TendrilConfig(control="displacement")
MODEL = CONFIG.model()
GEOMETRY = TendonGeometry(MODEL, CONFIG.routing)


def test_the_integrator_moves_the_motors_as_the_bends_shorten_the_tendons():
    integrator = TendonPrimitiveIntegrator(GEOMETRY, period=0.01, max_bend=0.5)
    context = integrator.CreateDefaultContext()
    rate = np.array([0.02, -0.01, 0.0, 0.03, 0.01, 0.0])
    integrator.GetInputPort("primitive").FixValue(context, rate)
    simulator = Simulator(integrator, context)
    simulator.AdvanceTo(1.0)
    bends = context.get_discrete_state(integrator.bend_state).CopyToVector()
    np.testing.assert_allclose(bends, rate * 1.0, atol=0.011 * np.abs(rate).max())
    x = integrator.GetOutputPort("motor_positions").Eval(context)
    shortening = GEOMETRY.rest_lengths - GEOMETRY.lengths(MODEL.constant_curvature(bends))
    pretension = 0.5 / CONFIG.routing.stiffness
    # first order in the bends: the take-up equals the routed path's shortening
    np.testing.assert_allclose(x - pretension, shortening, atol=2e-6)
    integrator.GetInputPort("primitive").FixValue(context, np.full(6, 10.0))
    simulator.AdvanceTo(2.0)
    assert np.all(context.get_discrete_state(integrator.bend_state).CopyToVector() == 0.5)
    integrator.GetInputPort("primitive").FixValue(context, np.full(6, np.nan))
    with pytest.raises(SimulationError, match="primitive"):
        simulator.AdvanceTo(3.0)


def test_every_drawn_point_has_a_centred_view_and_the_view_sees_it():
    points = inspection_points(MODEL, 3, seed=2)
    rng = np.random.default_rng(2)
    view = InspectionView(MODEL, [p.target for p in points], view_length=0.2)
    context = view.CreateDefaultContext()
    for k, point in enumerate(points):
        q = MODEL.constant_curvature(rng.uniform(-0.9, 0.9, (3, 2)))  # the draw's own configuration
        view.GetInputPort("state").FixValue(context, np.concatenate([q, np.zeros(MODEL.nq)]))
        view.GetInputPort("goal_index").FixValue(context, [k])
        task = view.GetOutputPort("task").Eval(context)
        np.testing.assert_allclose(task[:3], point.viewpoint, atol=1e-12)
        np.testing.assert_allclose(task[3:], 0.0, atol=1e-12)
    # a target to the side of the straight robot's axis: bearing atan2(x, z)
    side = InspectionView(MODEL, [[0.3, 0.0, 1.5]], view_length=1.0)
    context = side.CreateDefaultContext()
    side.GetInputPort("state").FixValue(context, np.concatenate([MODEL.rest_q, np.zeros(MODEL.nq)]))
    side.GetInputPort("goal_index").FixValue(context, [0])
    task = side.GetOutputPort("task").Eval(context)
    np.testing.assert_allclose(task[3:], [np.arctan2(0.3, 0.3), 0.0], atol=1e-12)


def test_configuration_errors_are_named():
    with pytest.raises(ValueError, match="control"):
        TendrilInspectionConfig(tendril=TendrilConfig(control="tension"))
    with pytest.raises(ValueError, match="target"):
        InspectionPoint(viewpoint=[0, 0, 1], target=[0, 0, 1.001])
    with pytest.raises(ValueError, match="view_length"):
        TendrilInspectionConfig(view_length=0.0)
    config = TendrilInspectionConfig()
    assert 0.07 < config.centred_offset() < 0.08  # 5% of 160 px at a 60 degree vertical view
