"""HaptOct master: device, operator, impedance display, master kinematics (fixed inputs)."""

import numpy as np
import pytest

from continuum_drake.haptoct import (
    Bound,
    DeviceDynamics,
    HaptOctDevice,
    HaptOctImpedance,
    ImpedanceParams,
    MasterKinematics,
    Operator,
    OperatorParams,
    default_scaling,
    error_to_master_matrix,
)
from continuum_drake.kinematics import tendon_jacobian, tendon_lengths
from continuum_drake.params import HAPTOCT, OCTARM

D = HAPTOCT.cable_offset


def step(system, context, n=1):
    """n periodic updates (the system's unique periodic discrete update), time unchanged."""
    for _ in range(n):
        context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context).Clone())


def test_device_lengths_are_quantized_encoder_counts():
    q0 = np.array([0.1, -0.2, 0.12, 0.0, 0.0, 0.11, 0.3, 0.05, 0.15])
    device = HaptOctDevice(initial=q0)
    context = device.CreateDefaultContext()
    lengths = device.GetOutputPort("cable_lengths").Eval(context)
    counts = lengths / HAPTOCT.encoder_resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    exact = np.concatenate([tendon_lengths(*q0[3 * i : 3 * i + 3], D) for i in range(3)])
    assert np.abs(lengths - exact).max() <= HAPTOCT.encoder_resolution / 2 + 1e-12


def test_cable_tension_opposes_that_cables_extension():
    q0 = np.array([0, 0, 0.15] * 3, dtype=float)
    device = HaptOctDevice(initial=q0)
    context = device.CreateDefaultContext()
    device.GetInputPort("operator_force").FixValue(context, np.zeros(9))
    forces = np.zeros(9)
    forces[6] = 2.0  # distal cable 1 pulls
    device.GetInputPort("cable_forces").FixValue(context, forces)
    step(device, context, 200)
    q = device.GetOutputPort("configuration").Eval(context)
    # Pulling cable 1 (on +x) shortens it: s decreases, v increases (l1 = s - d v).
    assert q[8] < 0.15 and q[7] > 0
    np.testing.assert_allclose(q[:6], q0[:6])
    # Negative tensions are ignored: cables cannot push.
    device2 = HaptOctDevice(initial=q0)
    c2 = device2.CreateDefaultContext()
    device2.GetInputPort("operator_force").FixValue(c2, np.zeros(9))
    device2.GetInputPort("cable_forces").FixValue(c2, -forces)
    step(device2, c2, 50)
    np.testing.assert_allclose(device2.GetOutputPort("configuration").Eval(c2), q0)


def test_device_stops_and_damping():
    device = HaptOctDevice(initial=np.array([0, 0, 0.19] * 3, dtype=float))
    context = device.CreateDefaultContext()
    device.GetInputPort("operator_force").FixValue(context, np.tile([0.0, 0.0, 5.0], 3))
    device.GetInputPort("cable_forces").FixValue(context, np.zeros(9))
    step(device, context, 500)
    q = device.GetOutputPort("configuration").Eval(context)
    np.testing.assert_allclose(q[2::3], HAPTOCT.max_length)  # extension stop at 100%
    # Terminal velocity under a constant force is force / damping (friction-held device).
    free = HaptOctDevice(initial=np.array([0, 0, 0.12] * 3, dtype=float))
    c = free.CreateDefaultContext()
    free.GetInputPort("operator_force").FixValue(c, np.tile([0.03, 0.0, 0.0], 3))
    free.GetInputPort("cable_forces").FixValue(c, np.zeros(9))
    step(free, c, 100)
    assert free.GetOutputPort("velocity").Eval(c)[0] == pytest.approx(
        0.03 / DeviceDynamics().bend_damping, rel=1e-3
    )


def test_operator_is_a_spring_damper_to_the_intent():
    target = np.arange(9, dtype=float) * 0.01
    operator = Operator(lambda t: (target, np.zeros(9)), 3, OperatorParams())
    context = operator.CreateDefaultContext()
    operator.GetInputPort("device_configuration").FixValue(context, np.zeros(9))
    operator.GetInputPort("device_velocity").FixValue(context, np.ones(9))
    p = OperatorParams()
    k = np.tile([p.bend_stiffness, p.bend_stiffness, p.axial_stiffness], 3)
    b = np.tile([p.bend_damping, p.bend_damping, p.axial_damping], 3)
    np.testing.assert_allclose(operator.GetOutputPort("force").Eval(context), k * target - b)


def impedance_context(params, lengths, error):
    impedance = HaptOctImpedance(params)
    context = impedance.CreateDefaultContext()
    impedance.GetInputPort("cable_lengths").FixValue(context, lengths)
    impedance.GetInputPort("slave_error").FixValue(context, error)
    return impedance, context


def settled_forces(impedance, context):
    step(impedance, context, 100)  # past the slew limit
    return impedance.GetOutputPort("cable_forces").Eval(context)


def test_impedance_error_and_max_length_terms():
    params = ImpedanceParams(
        C_e=1000.0, C_de=0.0, C_max=400.0, l_max=(0.2, 0.2, 0.13), force_limit=8.0
    )
    lengths = np.array([0.1] * 6 + [0.135, 0.131, 0.125])
    error = np.array([0.001, -0.002, 0.0, 0, 0, 0, 0, 0, 0.02])
    F = settled_forces(*impedance_context(params, lengths, error))
    expected = np.array(
        [1.0, 0.0, 0.0, 0, 0, 0, 400 * 0.005, 400 * 0.001, 8.0]
    )  # last: 20 N clipped
    np.testing.assert_allclose(F, expected, atol=1e-12)


def test_impedance_bound_pulls_only_cables_that_lengthen():
    params = ImpedanceParams(C_e=0.0, C_de=0.0, bounds=(Bound(2, "u", 0.0, +1, gain=20.0),))
    for u, expect_force in ((0.3, True), (-0.3, False)):
        lengths = np.concatenate(
            [tendon_lengths(0, 0, 0.115, D)] * 2 + [tendon_lengths(u, 0.1, 0.115, D)]
        )
        F = settled_forces(*impedance_context(params, lengths, np.zeros(9)))
        assert F[6] == 0.0 and F[8] == 0.0  # cable 1 independent of u; cable 3 would have to push
        if expect_force:
            assert F[7] == pytest.approx(20.0 * 0.3 * np.sqrt(3) / 2, rel=1e-6)
        else:
            assert F[7] == 0.0
        assert np.all(F[:6] == 0.0)


def test_error_rate_is_estimated_per_packet_and_slew_is_limited():
    params = ImpedanceParams(
        C_e=0.0, C_de=10.0, force_limit=8.0, force_rate_limit=800.0
    )  # 0.32 N/update
    impedance, context = impedance_context(params, np.full(9, 0.115), np.zeros(9))
    step(impedance, context, 1)
    impedance.GetInputPort("slave_error").FixValue(context, np.full(9, 0.001))
    context.SetTime(0.0)
    step(impedance, context, 1)  # first packet: no previous one, rate 0
    assert np.all(impedance.GetOutputPort("cable_forces").Eval(context) == 0.0)
    context.SetTime(0.05)
    impedance.GetInputPort("slave_error").FixValue(context, np.full(9, 0.003))
    step(impedance, context, 1)  # de = 0.002 / 0.05 = 0.04 m/s -> 0.4 N, reached within one update
    np.testing.assert_allclose(
        impedance.GetOutputPort("cable_forces").Eval(context), 0.32, atol=1e-12
    )  # slew 0.32 N
    step(impedance, context, 1)
    np.testing.assert_allclose(
        impedance.GetOutputPort("cable_forces").Eval(context), 0.4, atol=1e-12
    )


def test_master_kinematics_and_error_scaling():
    scaling = default_scaling(OCTARM)
    master = MasterKinematics(scaling)
    context = master.CreateDefaultContext()
    q_master = np.array([0.2, -0.1, 0.115, 0.0, 0.3, 0.10, -0.4, 0.0, 0.13])
    lengths = np.concatenate([tendon_lengths(*q_master[3 * i : 3 * i + 3], D) for i in range(3)])
    master.GetInputPort("cable_lengths").FixValue(context, lengths)
    command = master.GetOutputPort("command").Eval(context)
    np.testing.assert_allclose(
        command[[0, 1, 3, 4, 6, 7]], q_master[[0, 1, 3, 4, 6, 7]], atol=1e-12
    )
    np.testing.assert_allclose(command[2], OCTARM[0].length, rtol=1e-9)  # mid-range <-> 11.5 cm
    np.testing.assert_allclose(command[5], OCTARM[1].s_min, rtol=1e-9)
    np.testing.assert_allclose(command[8], OCTARM[2].s_max, rtol=1e-9)  # 13 cm <-> +30%
    # A slave configuration error maps to the master error of the same configuration error.
    E = error_to_master_matrix(scaling, OCTARM)
    dq_slave = np.array([0.01, -0.02, 0.003] * 3)
    e_slave = np.concatenate(
        [tendon_jacobian(s.d) @ dq_slave[3 * i : 3 * i + 3] for i, s in enumerate(OCTARM)]
    )
    G, _ = scaling.matrices()
    dq_master = np.linalg.solve(G, dq_slave)
    e_master = np.concatenate([tendon_jacobian(D) @ dq_master[3 * i : 3 * i + 3] for i in range(3)])
    np.testing.assert_allclose(E @ e_slave, e_master, atol=1e-15)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: ImpedanceParams(force_limit=0.0), "force_limit"),
        (lambda: ImpedanceParams(C_e=-1.0), "C_e"),
        (lambda: ImpedanceParams(l_max=(0.1, -0.2, 0.1)), "l_max"),
        (lambda: Bound(0, "w"), "axis"),
        (lambda: Bound(0, "u", side=2), "side"),
        (lambda: HaptOctImpedance(ImpedanceParams(bounds=(Bound(5, "u"),))), "bound section"),
        (lambda: DeviceDynamics(axial_mass=0.0), "axial_mass"),
        (lambda: OperatorParams(bend_stiffness=-3.0), "bend_stiffness"),
        (lambda: HaptOctDevice(rate=0.0), "rate"),
        (lambda: Operator("not callable"), "intent"),
    ],
)
def test_bad_parameters_raise_naming_them(make, name):
    with pytest.raises(ValueError, match=name):
        make()


def test_non_finite_inputs_raise_with_port_names():
    impedance, context = impedance_context(ImpedanceParams(), np.full(9, 0.1), np.full(9, np.nan))
    with pytest.raises(ValueError, match="'slave_error'"):
        step(impedance, context)
    device = HaptOctDevice()
    c = device.CreateDefaultContext()
    device.GetInputPort("operator_force").FixValue(c, np.full(9, np.inf))
    device.GetInputPort("cable_forces").FixValue(c, np.zeros(9))
    with pytest.raises(ValueError, match="'operator_force'"):
        step(device, c)
