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
    """n haptic periods of the system (its haptic and link-window events) from the context's
    time."""
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(system, context)
    simulator.AdvanceTo(context.get_time() + n * 4e-4 + 1e-9)


def test_wave_transform_power_identity():
    b = 40.0
    xdot, v = np.array([0.03, -0.02]), np.array([0.1, 0.05])
    master, context = master_context(WaveParams(b=b, passivity_control=False), xdot, v)
    update(master, context, 100)  # past one link period: wave_out holds the window's mean u
    u = master.GetOutputPort("wave_out").Eval(context)[:2]
    F = master.GetOutputPort("master_force").Eval(context) - 3.0
    np.testing.assert_allclose(F, b * xdot - math.sqrt(2 * b) * v)
    np.testing.assert_allclose(u, math.sqrt(2 * b) * xdot - v, rtol=1e-9)
    np.testing.assert_allclose(F * xdot, (u**2 - v**2) / 2, atol=1e-12)  # power = (u^2 - v^2) / 2


@pytest.mark.parametrize("control", [False, True])
def test_passivity_controller_keeps_observed_energy_non_negative(control):
    # A returning wave that makes the channel push energy into the operator.
    master, context = master_context(
        WaveParams(b=40.0, passivity_control=control), np.array([0.02, 0.0]), np.array([0.2, 0.0])
    )
    energies = []
    for _ in range(40):
        update(master, context, 5)
        energies.append(master.GetOutputPort("observed_energy").Eval(context)[0])
    if control:
        assert min(energies) >= -1e-12
    else:
        assert energies[-1] < -1e-3


def test_slave_end_is_stable_for_stiff_couplings():
    slave = WaveSlave(
        1, [0.1], WaveParams(b=1.0, drift_gain=0.0), rate=2500.0, coupling=1e5
    )  # C dt / b = 40
    context = slave.CreateDefaultContext()
    slave.GetInputPort("wave_in").FixValue(context, [0.0, 0.1])
    slave.GetInputPort("slave_position").FixValue(context, [0.12])
    update(slave, context, 50)
    assert slave.GetOutputPort("command").Eval(context)[0] == pytest.approx(0.12, abs=1e-6)
    with pytest.raises(ValueError, match="b"):
        WaveParams(b=0.0)


@pytest.mark.slow
def test_wave_teleoperation_at_half_a_second_keeps_observed_energy_non_negative():
    from continuum_drake.experiments.teleoperation import run_teleoperation

    result = run_teleoperation("unknown_obstacle", one_way_delay=0.5, duration=14.0, channel="wave")
    s = result.signals
    assert result.summary["finite"]
    assert s["observed_energy"].min() >= -1e-9
    assert (
        np.abs(s["slave_section_bends"][:, 6:8]).max() < 1.0
    )  # bounded: follows the +-0.6 rad sweep
    assert np.abs(s["slave_section_bends"][:, 6:8]).max() > 0.3  # ... and does follow it


def test_passivity_observer_integrates_port_power():
    from continuum_drake.network import PassivityObserver

    observer = PassivityObserver(2, rate=1000.0)
    context = observer.CreateDefaultContext()
    observer.GetInputPort("force").FixValue(context, [2.0, -1.0])
    observer.GetInputPort("velocity").FixValue(context, [0.5, 0.5])
    update(observer, context, 1)  # 0.4 ms: one update at t = 0
    assert observer.GetOutputPort("observed_energy").Eval(context)[0] == pytest.approx(1e-3 * 0.5)


def test_wave_variable_link_is_one_diagram_with_named_ports():
    from continuum_drake.network import LinkParams, WaveVariableLink

    link = WaveVariableLink(
        9, master_to_slave=LinkParams(delay=0.5), initial_master_position=np.full(9, 0.115)
    )
    inputs = {link.get_input_port(i).get_name() for i in range(link.num_input_ports())}
    outputs = {link.get_output_port(i).get_name() for i in range(link.num_output_ports())}
    assert inputs == {"master_velocity", "master_position", "slave_position"}
    assert outputs == {"master_force", "observed_energy", "command", "command_age"}
    context = link.CreateDefaultContext()
    np.testing.assert_allclose(link.GetOutputPort("command").Eval(context), 0.115)
