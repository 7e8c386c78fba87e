"""The proximal model (2.4's unfelt proximal contact): the slave's fit recovers a known
compliance, the master's prediction is C times the contact moment its model implies, and the
channel carries it (one process only)."""

from dataclasses import replace

import numpy as np
import pytest

from continuum_drake.errors import SimulationError
from continuum_drake.kinematics import tendon_jacobian
from continuum_drake.network.proximal_model import (
    ProximalComplianceEstimator,
    ProximalModelParams,
    ProximalPrediction,
)
from continuum_drake.params import HAPTOCT
from continuum_drake.robot import RobotConfig
from continuum_drake.teleop import MakeTeleoperation, TeleopConfig
from continuum_drake.teleop.channels import ModelMediatedChannelConfig

MODEL = RobotConfig().model([0.0, 0.0, 0.0], extensible=True)
C = np.array([[0.01, -0.002], [-0.004, 0.006], [0.003, 0.001]])  # m / N m


def _distal_moment_forces(f):
    tau = np.zeros(MODEL.nq)
    joints = np.flatnonzero(MODEL.segment_section == 2)
    tau[MODEL.u_index[joints]], tau[MODEL.v_index[joints]] = f
    return tau


def test_the_estimator_recovers_a_known_compliance():
    params = ProximalModelParams(min_samples=5)
    estimator = ProximalComplianceEstimator(MODEL, params)
    context = estimator.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(60):
        f = rng.normal(scale=0.5, size=2)
        error = np.zeros(9)
        error[0:3] = C @ f
        estimator.GetInputPort("slave_error").FixValue(context, error)
        estimator.GetInputPort("contact_forces").FixValue(context, _distal_moment_forces(f))
        context.SetDiscreteState(estimator.EvalUniquePeriodicDiscreteUpdate(context))
    model = estimator.GetOutputPort("proximal_model").Eval(context)
    assert model[0] == 1.0
    assert model[1:].reshape(3, 2) == pytest.approx(C, abs=1e-5)


def test_free_motion_fits_nothing():
    estimator = ProximalComplianceEstimator(MODEL, ProximalModelParams(min_samples=1))
    context = estimator.CreateDefaultContext()
    estimator.GetInputPort("slave_error").FixValue(context, np.full(9, 0.01))
    estimator.GetInputPort("contact_forces").FixValue(context, np.zeros(MODEL.nq))
    context.SetDiscreteState(estimator.EvalUniquePeriodicDiscreteUpdate(context))
    assert estimator.GetOutputPort("proximal_model").Eval(context)[0] == 0.0
    estimator.GetInputPort("contact_forces").FixValue(context, np.full(MODEL.nq, np.nan))
    with pytest.raises(SimulationError, match="contact_forces"):
        estimator.EvalUniquePeriodicDiscreteUpdate(context)


def test_the_prediction_is_the_compliance_times_the_modelled_moment():
    prediction = ProximalPrediction(ProximalModelParams(error_rate=1e6))
    context = prediction.CreateDefaultContext()
    J = tendon_jacobian(HAPTOCT.cable_offset)
    x = np.array([0.0, 0.25, 0.0])  # the master's distal bends (u, v) [rad] and extension
    lengths = np.zeros(9)
    lengths[6:9] = J @ x
    normal, c, K = np.array([0.0, 1.0]), 0.2, 4.0
    prediction.GetInputPort("model").FixValue(context, [1.0, *normal, c, K, 0.01, 0.1])
    prediction.GetInputPort("proximal_model").FixValue(context, [1.0, *C.ravel()])
    prediction.GetInputPort("cable_lengths").FixValue(context, lengths)
    context.SetDiscreteState(prediction.EvalUniquePeriodicDiscreteUpdate(context))
    error = prediction.GetOutputPort("section_error").Eval(context)
    expected = C @ (-K * (0.25 - c) * normal)
    assert error[0:3] == pytest.approx(expected, rel=1e-9)
    assert np.all(error[3:] == 0.0)
    # At the default rate, one tick moves it by 0.01 m/s / 2.5 kHz at most.
    slow = ProximalPrediction(ProximalModelParams())
    slow_context = slow.CreateDefaultContext()
    for name in ("model", "proximal_model", "cable_lengths"):
        slow.GetInputPort(name).FixValue(slow_context, prediction.GetInputPort(name).Eval(context))
    step = slow.EvalUniquePeriodicDiscreteUpdate(slow_context).value()
    assert np.abs(step).max() == pytest.approx(min(4e-6, np.abs(expected).max()))
    # Without a valid proximal model, or outside the modelled wall, nothing.
    prediction.GetInputPort("proximal_model").FixValue(context, [0.0, *C.ravel()])
    context.SetDiscreteState(prediction.EvalUniquePeriodicDiscreteUpdate(context))
    assert np.all(prediction.GetOutputPort("section_error").Eval(context) == 0.0)
    prediction.GetInputPort("proximal_model").FixValue(context, [1.0, *C.ravel()])
    lengths[6:9] = J @ np.array([0.0, 0.1, 0.0])
    prediction.GetInputPort("cable_lengths").FixValue(context, lengths)
    context.SetDiscreteState(prediction.EvalUniquePeriodicDiscreteUpdate(context))
    assert np.all(prediction.GetOutputPort("section_error").Eval(context) == 0.0)


def test_params_are_checked():
    with pytest.raises(ValueError, match="differ"):
        ProximalModelParams(section=2, contact_section=2)
    with pytest.raises(ValueError, match="contact_section"):
        ProximalComplianceEstimator(MODEL, ProximalModelParams(contact_section=5))


def test_the_channel_carries_the_proximal_model_in_one_process_only():
    channel = ModelMediatedChannelConfig(proximal_model=ProximalModelParams())
    diagram = MakeTeleoperation(replace(TeleopConfig(duration=0.1), channel=channel))
    names = {s.get_name() for s in diagram.GetSystems()}
    assert {"proximal_estimator", "proximal_prediction"} <= names
    assert diagram.HasOutputPort("predicted_proximal_error")
    with pytest.raises(ValueError, match="LCM"):
        channel.add_slave_half(None, None, None, None)
    with pytest.raises(ValueError, match="one section"):
        ModelMediatedChannelConfig(proximal_model=ProximalModelParams(section=1, contact_section=0))
