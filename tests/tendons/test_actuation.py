"""TendonActuation as a Drake system: its two control modes, slack, scalar conversion, bad
input."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from continuum_drake.errors import SimulationError
from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel
from continuum_drake.tendons import TendonActuation, TendonRouting

MODEL = PccModel(OCTARM[:2], 2, gravity=(0, 0, 0))
ROUTING = TendonRouting(offset=0.02, stiffness=1000.0, damping=10.0)


def _outputs(system, x, command):
    context = system.CreateDefaultContext()
    system.GetInputPort("state").FixValue(context, x)
    system.get_input_port(1).FixValue(context, command)
    names = ("generalized_force", "tensions", "motor_positions", "path_lengths", "anchor_tensions")
    return {name: system.GetOutputPort(name).Eval(context) for name in names}


def _force_difference(system, x, command, k, h):
    """Central difference of the float system's generalized force in state entry k."""
    e = np.zeros(2 * MODEL.nq)
    e[k] = h
    plus = _outputs(system, x + e, command)["generalized_force"]
    minus = _outputs(system, x - e, command)["generalized_force"]
    return (plus - minus) / (2 * h)


def test_tension_control_is_slack_below_zero_and_reports_where_the_motor_went():
    system = TendonActuation(MODEL, ROUTING, "tension")
    x = np.concatenate([MODEL.rest_q + 0.05, np.zeros(MODEL.nq)])
    command = np.array([2.0, -1.0, 0.0, 3.0, 1.0, -5.0])
    out = _outputs(system, x, command)
    np.testing.assert_array_equal(out["tensions"], np.maximum(command, 0))
    geometry = system.geometry
    np.testing.assert_allclose(out["path_lengths"], geometry.lengths(x[: MODEL.nq]))
    np.testing.assert_allclose(
        out["motor_positions"],
        geometry.rest_lengths - out["path_lengths"] + out["tensions"] / ROUTING.stiffness,
    )
    J = geometry.jacobian(x[: MODEL.nq])
    np.testing.assert_allclose(out["generalized_force"], -J.T @ out["tensions"], atol=1e-14)


def test_displacement_control_pulls_through_the_tendon_elasticity():
    system = TendonActuation(MODEL, ROUTING, "displacement")
    q = MODEL.rest_q + 0.05
    qd = np.full(MODEL.nq, 0.1)
    geometry = system.geometry
    lengths = geometry.lengths(q)
    rates = geometry.jacobian(q) @ qd
    # the first motor takes up 2 mm more than the shortening, the second 2 mm less (slack)
    command = geometry.rest_lengths - lengths
    command[0] += 0.002
    command[1] -= 0.002
    out = _outputs(system, np.concatenate([q, qd]), command)
    stretch = lengths - geometry.rest_lengths + command
    expected = np.where(stretch > 0, ROUTING.stiffness * stretch + ROUTING.damping * rates, 0)
    np.testing.assert_allclose(out["tensions"], np.maximum(expected, 0), atol=1e-12)
    assert out["tensions"][0] > 1.0 and out["tensions"][1] == 0.0
    np.testing.assert_array_equal(out["motor_positions"], command)


def test_autodiff_outputs_equal_float_and_differentiate_the_force():
    system = TendonActuation(MODEL, ROUTING, "tension")
    ad = system.ToAutoDiffXd()
    x = np.concatenate([MODEL.rest_q + 0.1, np.zeros(MODEL.nq)])
    command = np.linspace(1, 3, 6)
    context = ad.CreateDefaultContext()
    ad.GetInputPort("state").FixValue(context, InitializeAutoDiff(x))
    ad.GetInputPort("tensions").FixValue(context, command)
    force = ad.GetOutputPort("generalized_force").Eval(context)
    value = np.array([f.value() for f in force])
    np.testing.assert_allclose(value, _outputs(system, x, command)["generalized_force"], atol=1e-14)
    gradient = ExtractGradient(force)
    for k in (0, 3):
        numeric = _force_difference(system, x, command, k, 1e-6)
        np.testing.assert_allclose(gradient[:, k], numeric, atol=1e-7)


def test_bad_input_is_named():
    system = TendonActuation(MODEL, ROUTING, "tension")
    x = np.zeros(2 * MODEL.nq)
    with pytest.raises(SimulationError, match="tensions"):
        _outputs(system, x, np.array([1.0, np.nan, 0, 0, 0, 0]))
    with pytest.raises(SimulationError, match="state"):
        _outputs(system, np.full(2 * MODEL.nq, np.inf), np.zeros(6))
    with pytest.raises(ValueError, match="control"):
        TendonActuation(MODEL, ROUTING, "pressure")


@pytest.mark.parametrize("control", ["tension", "displacement"])
def test_autodiff_differentiates_friction_and_elasticity(control):
    """With capstan friction and either control, the AutoDiffXd force's derivatives in the state
    (q and qd: friction depends on the sliding speed) are the float's finite differences."""
    from dataclasses import replace

    routing = replace(ROUTING, friction=0.2, friction_velocity=0.05)
    system = TendonActuation(MODEL, routing, control)
    ad = system.ToAutoDiffXd()
    geometry = system.geometry
    x = np.concatenate([MODEL.rest_q + 0.1, np.full(MODEL.nq, 0.02)])
    if control == "tension":
        command = np.linspace(1, 3, 6)
    else:  # every tendon taut: 1 mm beyond its shortening
        command = geometry.rest_lengths - geometry.lengths(x[: MODEL.nq]) + 0.001
    context = ad.CreateDefaultContext()
    ad.GetInputPort("state").FixValue(context, InitializeAutoDiff(x))
    ad.get_input_port(1).FixValue(context, command)
    gradient = ExtractGradient(ad.GetOutputPort("generalized_force").Eval(context))
    for k in (1, MODEL.nq + 1, MODEL.nq + 5):
        numeric = _force_difference(system, x, command, k, 1e-7)
        np.testing.assert_allclose(gradient[:, k], numeric, atol=1e-6)
    assert np.abs(gradient[:, MODEL.nq :]).max() > 1e-6  # friction and damping feel qd
