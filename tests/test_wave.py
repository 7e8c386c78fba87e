"""Wave-variable channel ends: wave identities, passivity observer/controller, implicit slave."""

import math

import numpy as np
import pytest

from continuum_drake.network import WaveMaster, WaveParams, WaveSlave


def master_context(params, xdot, v):
    master = WaveMaster(2, params, rate=2500.0, pretension=3.0, force_limit=20.0)
    context = master.CreateDefaultContext()
    master.GetInputPort("master_velocity").FixValue(context, xdot)
    master.GetInputPort("master_position").FixValue(context, np.zeros(2))
    master.GetInputPort("wave_in").FixValue(context, v)
    return master, context


def update(system, context, n=1):
    for _ in range(n):
        context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context).Clone())


def test_wave_transform_power_identity():
    b = 40.0
    xdot, v = np.array([0.03, -0.02]), np.array([0.1, 0.05])
    master, context = master_context(WaveParams(b=b, passivity_control=False), xdot, v)
    u = master.GetOutputPort("wave_out").Eval(context)[:2]
    update(master, context)
    F = master.GetOutputPort("master_force").Eval(context) - 3.0
    np.testing.assert_allclose(F, b * xdot - math.sqrt(2 * b) * v)
    np.testing.assert_allclose(F * xdot, (u**2 - v**2) / 2, atol=1e-12)  # power = (u^2 - v^2) / 2


@pytest.mark.parametrize("control", [False, True])
def test_passivity_controller_keeps_observed_energy_non_negative(control):
    # A returning wave that makes the channel push energy into the operator.
    master, context = master_context(WaveParams(b=40.0, passivity_control=control), np.array([0.02, 0.0]),
                                     np.array([0.2, 0.0]))
    energies = []
    for _ in range(200):
        update(master, context)
        energies.append(master.GetOutputPort("observed_energy").Eval(context)[0])
    if control:
        assert min(energies) >= -1e-12
    else:
        assert energies[-1] < -1e-3


def test_slave_end_is_stable_for_stiff_couplings():
    slave = WaveSlave(1, [0.1], WaveParams(b=1.0, drift_gain=0.0), rate=250.0, coupling=1e5)  # C dt / b = 400
    context = slave.CreateDefaultContext()
    slave.GetInputPort("wave_in").FixValue(context, [0.0, 0.1])
    slave.GetInputPort("slave_position").FixValue(context, [0.12])
    update(slave, context, 50)
    assert slave.GetOutputPort("command").Eval(context)[0] == pytest.approx(0.12, abs=1e-6)
    with pytest.raises(ValueError, match="b"):
        WaveParams(b=0.0)
