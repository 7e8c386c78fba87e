"""The teleoperation loop's Python systems convert to AutoDiffXd (``ToAutoDiffXd``), and their
AutoDiffXd derivatives equal central differences of the float systems (fixed inputs)."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.systems.analysis import Simulator_

from continuum_drake.haptoct import (
    Bound,
    HaptOctDevice,
    HaptOctImpedance,
    ImpedanceParams,
    MasterKinematics,
    Operator,
    default_scaling,
)
from continuum_drake.network import LinkParams, NetworkLink
from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel
from continuum_drake.slave import SlaveController

RNG = np.random.default_rng(3)


def _groups(context):
    return [
        context.get_discrete_state(i).CopyToVector()
        for i in range(context.num_discrete_state_groups())
    ]


def _set_groups(context, x, sizes):
    start = 0
    for i, size in enumerate(sizes):
        context.SetDiscreteState(i, x[start : start + size])
        start += size


def _fixed(system, context, inputs):
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, value)


def central_difference(f, z0, step=1e-7):
    return np.array([(f(z0 + step * e) - f(z0 - step * e)) / (2 * step) for e in np.eye(z0.size)]).T


def update_jacobians(system, state, inputs, time=0.0):
    """(AutoDiffXd, central-difference) Jacobians of the system's unique periodic discrete
    update with respect to [all discrete state; inputs in order]."""
    sizes = [np.size(s) for s in state]
    z0 = np.concatenate([*state, *inputs.values()])
    input_sizes = [np.size(v) for v in inputs.values()]

    def split(z):
        x, rest = z[: sum(sizes)], z[sum(sizes) :]
        values = np.split(rest, np.cumsum(input_sizes)[:-1])
        return x, dict(zip(inputs, values))

    def evaluate(sys, z):
        context = sys.CreateDefaultContext()
        context.SetTime(time)
        x, u = split(z)
        _set_groups(context, x, sizes)
        _fixed(sys, context, u)
        update = sys.EvalUniquePeriodicDiscreteUpdate(context)
        return np.concatenate([update.get_vector(i).CopyToVector() for i in range(len(sizes))])

    J = ExtractGradient(evaluate(system.ToAutoDiffXd(), InitializeAutoDiff(z0).ravel()))
    return J, central_difference(lambda z: evaluate(system, z), z0)


def output_jacobians(system, port, inputs):
    """(AutoDiffXd, central-difference) Jacobians of an output with respect to the inputs."""
    z0 = np.concatenate(list(inputs.values()))
    cuts = np.cumsum([np.size(v) for v in inputs.values()])[:-1]

    def evaluate(sys, z):
        context = sys.CreateDefaultContext()
        _fixed(sys, context, dict(zip(inputs, np.split(z, cuts))))
        return np.array(sys.GetOutputPort(port).Eval(context))

    J = ExtractGradient(evaluate(system.ToAutoDiffXd(), InitializeAutoDiff(z0).ravel()))
    return J, central_difference(lambda z: evaluate(system, z), z0)


def test_device_update():
    device = HaptOctDevice(quantize_encoder=False)
    q = np.array([0.1, -0.2, 0.12, 0.0, 0.05, 0.11, 0.3, 0.05, 0.15])
    state = [q, RNG.standard_normal(9) * 0.01, device.cable_lengths(q)]
    inputs = {
        "operator_force": RNG.standard_normal(9) * 0.1,
        "cable_forces": np.abs(RNG.standard_normal(9)) + 0.5,
    }
    J, reference = update_jacobians(device, state, inputs)
    np.testing.assert_allclose(J, reference, atol=1e-6 * np.abs(reference).max())
    # With the encoder on, the reading is piecewise constant: zero derivative.
    J_quantized, _ = update_jacobians(HaptOctDevice(), state, inputs)
    assert np.all(J_quantized[18:27] == 0) and np.abs(J_quantized[:18]).max() > 0


def test_impedance_update_with_deadband_bound_and_max_length():
    params = ImpedanceParams(
        C_e=450.0,
        C_de=10.0,
        pretension=2.0,
        error_deadband=3e-4,
        force_limit=20.0,
        force_rate_limit=1e6,
        l_max=(0.2, 0.2, 0.13),
        C_max=400.0,
        bounds=(Bound(2, "u", 0.0, +1, gain=20.0),),
    )
    impedance = HaptOctImpedance(params)
    device = HaptOctDevice()
    lengths = device.cable_lengths(np.array([0.0, 0.0, 0.12, 0.0, 0.0, 0.12, 0.2, 0.05, 0.135]))
    last = RNG.standard_normal(9) * 1e-3
    memory = np.concatenate([last, RNG.standard_normal(9) * 1e-2, [0.01]])
    error = last + 2e-3  # a new packet, outside the deadband
    J, reference = update_jacobians(
        impedance,
        [np.full(9, 3.0), memory],
        {"cable_lengths": lengths, "slave_error": error},
        time=0.05,
    )
    np.testing.assert_allclose(J, reference, atol=1e-6 * np.abs(reference).max())
    assert np.abs(J[:9, -18:-9]).max() > 0  # the bound's and the max length's terms are active


def test_controller_update():
    model = PccModel(OCTARM, 2, extensible=True, gravity=(0.0, 0.0, 0.0))
    controller = SlaveController(model)
    x = controller.CreateDefaultContext().get_discrete_state(0).CopyToVector()
    x[-1] = 1.0  # started
    lengths = model.tendon_lengths(model.rest_q) + RNG.standard_normal(9) * 1e-4
    # (bends within one update's slew step, 0.04 rad, or well beyond it: no entry on its edge)
    command = np.array([0.05, -0.02, 0.11, 0.0, 0.03, 0.12, -0.035, 0.0, 0.115])
    J, reference = update_jacobians(
        controller, [x], {"command": command, "command_age": [0.01], "muscle_lengths": lengths}
    )
    scale = np.abs(reference).max(axis=1, keepdims=True) + 1e-12  # rows in Pa and in m
    np.testing.assert_allclose(J / scale, reference / scale, atol=1e-6)


def test_operator_and_master_kinematics_outputs():
    operator = Operator(lambda t: (np.full(9, 0.1), np.zeros(9)))
    J, reference = output_jacobians(
        operator,
        "force",
        {"device_configuration": RNG.standard_normal(9), "device_velocity": RNG.standard_normal(9)},
    )
    np.testing.assert_allclose(J, reference, atol=1e-7)
    master = MasterKinematics(default_scaling(OCTARM))
    lengths = HaptOctDevice().cable_lengths(
        np.array([0.1, -0.2, 0.12, 0.0, 0.05, 0.11, 0.3, 0.05, 0.15])
    )
    J, reference = output_jacobians(master, "command", {"cable_lengths": lengths})
    np.testing.assert_allclose(J, reference, rtol=1e-6, atol=1e-8)


def test_network_link_delivers_the_derivatives_it_sampled():
    link = NetworkLink(3, LinkParams(rate=26.0, delay=0.1)).ToAutoDiffXd()
    context = link.CreateDefaultContext()
    value = InitializeAutoDiff(np.array([1.0, 2.0, 3.0])).ravel()
    link.GetInputPort("input").FixValue(context, value)
    simulator = Simulator_[AutoDiffXd](link, context)
    simulator.AdvanceTo(0.05)
    held = np.array(link.GetOutputPort("output").Eval(context))
    assert ExtractGradient(held).size == 0 or np.all(
        ExtractGradient(held) == 0
    )  # nothing delivered yet
    simulator.AdvanceTo(0.11)
    delivered = np.array(link.GetOutputPort("output").Eval(context))
    np.testing.assert_array_equal([v.value() for v in delivered], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(ExtractGradient(delivered), np.eye(3))
    assert link.GetOutputPort("age").Eval(context)[0].value() == pytest.approx(
        0.11
    )  # the packet sent at t = 0


def test_differs_sees_values_and_derivatives():
    from continuum_drake._scalar import differs

    assert not differs(np.array([1.0, 2.0]), np.array([1.0, 2.0]))
    assert differs(np.array([1.0, 2.0]), np.array([1.0, 2.5]))
    seeded = InitializeAutoDiff(np.array([1.0, 2.0])).ravel()
    plain = np.array([AutoDiffXd(1.0), AutoDiffXd(2.0)])
    assert differs(seeded, plain) and differs(
        seeded, np.array([1.0, 2.0])
    )  # same values, new derivatives
    assert not differs(seeded, seeded.copy()) and not differs(plain, np.array([1.0, 2.0]))
