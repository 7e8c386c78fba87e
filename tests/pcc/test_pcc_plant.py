"""PccPlant as a Drake system: ports, no feedthrough, scalar conversion, linearisation, energy."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder, OutputPortSelection
from pydrake.systems.primitives import Linearize, LogVectorOutput

from continuum_drake.kinematics import tendon_lengths
from continuum_drake.params import OCTARM, OCTARM_CH3
from continuum_drake.pcc import PccModel, PccPlant, PccPlant_


@pytest.fixture(scope="module", params=["base", "midpoint"])
def model(request):
    return PccModel(OCTARM_CH3, joint_placement=request.param)


def fixed_context(plant, q, qd=None, tau=None):
    context = plant.CreateDefaultContext()
    plant.set_configuration(context, q, qd)
    plant.GetInputPort("tau").FixValue(context, np.zeros(plant.model.nq) if tau is None else tau)
    return context


def test_ports_and_outputs(model):
    plant = PccPlant(model)
    names = [plant.get_output_port(i).get_name() for i in range(plant.num_output_ports())]
    assert names == [
        "state",
        "q",
        "section_bends",
        "tendon_lengths",
        "backbone_points",
        "tip_position",
        "generalized_acceleration",
    ]
    assert [plant.get_input_port(i).get_name() for i in range(2)] == ["tau", "external_forces"]
    q = np.array([0.1, 0.2, 0.3, -0.1, 0.05, 0.0, -0.2, 0.4])
    context = fixed_context(plant, q)
    np.testing.assert_allclose(plant.GetOutputPort("q").Eval(context), q)
    bends = plant.GetOutputPort("section_bends").Eval(context)
    np.testing.assert_allclose(bends, [0.4, 0.1, -0.15, 0.4])
    lengths = plant.GetOutputPort("tendon_lengths").Eval(context)
    np.testing.assert_allclose(lengths[:3], tendon_lengths(0.4, 0.1, 0.19, OCTARM_CH3[0].d))
    points = plant.GetOutputPort("backbone_points").Eval(context).reshape(-1, 3)
    assert points.shape == (5, 3)
    np.testing.assert_allclose(points[0], 0.0)
    np.testing.assert_allclose(points[-1], plant.GetOutputPort("tip_position").Eval(context))
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if model.joint_placement == "base":
        np.testing.assert_allclose(chords, 0.095)  # straight segments
    else:  # two halves bent at the joint: the chord is l0 cos(angle / 2)
        assert np.all(chords < 0.095) and np.all(chords > 0.095 * np.cos(0.3))
    extensible = PccPlant(PccModel(OCTARM, extensible=True))
    assert extensible.GetOutputPort("section_bends").size() == 9
    assert extensible.num_continuous_states() == 2 * 15


def test_outputs_have_no_direct_feedthrough_and_a_feedback_loop_builds(model):
    """Every output but ``generalized_acceleration`` (qdd, what IMUs feel) depends on the state
    only, so a controller closes the loop on them."""
    plant = PccPlant(model)
    acceleration = plant.GetOutputPort("generalized_acceleration").get_index()
    for i in range(plant.num_input_ports()):
        for j in range(plant.num_output_ports()):
            assert plant.HasDirectFeedthrough(i, j) == (j == acceleration)
    builder = DiagramBuilder()
    plant = builder.AddSystem(PccPlant(model))
    pid = builder.AddSystem(PidController(kp=np.full(8, 5.0), ki=np.zeros(8), kd=np.full(8, 0.5)))
    builder.Connect(plant.GetOutputPort("state"), pid.get_input_port_estimated_state())
    builder.Connect(pid.get_output_port_control(), plant.GetInputPort("tau"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pid.get_input_port_desired_state().FixValue(pid.GetMyContextFromRoot(context), np.zeros(16))
    Simulator(diagram, context).AdvanceTo(0.05)


def test_external_forces_add_to_tau(model):
    plant = PccPlant(model)
    q = np.full(8, 0.1)
    c1 = fixed_context(plant, q, tau=np.full(8, 0.5))
    c2 = fixed_context(plant, q, tau=np.full(8, 0.2))
    plant.GetInputPort("external_forces").FixValue(c2, np.full(8, 0.3))
    np.testing.assert_allclose(
        plant.EvalTimeDerivatives(c1).CopyToVector(),
        plant.EvalTimeDerivatives(c2).CopyToVector(),
        atol=1e-12,
    )


def test_non_finite_input_raises_with_port_name(model):
    plant = PccPlant(model)
    context = fixed_context(plant, np.zeros(8), tau=np.full(8, np.nan))
    with pytest.raises(ValueError, match="'tau'"):
        plant.EvalTimeDerivatives(context)
    context = fixed_context(plant, np.zeros(8))
    plant.GetInputPort("external_forces").FixValue(context, np.full(8, np.inf))
    with pytest.raises(ValueError, match="'external_forces'"):
        plant.EvalTimeDerivatives(context)
    with pytest.raises(ValueError, match="dynamics"):
        PccPlant(model, "rk4")
    with pytest.raises(ValueError, match="model"):
        PccPlant("OctArm")
    with pytest.raises(ValueError, match="q must have shape"):
        plant.set_configuration(context, np.zeros(3))


@pytest.mark.parametrize("dynamics", ["multibody", "newton_euler"])
def test_scalar_conversion(model, dynamics):
    plant = PccPlant(model, dynamics)
    q = np.array([0.1, 0.2, 0.3, -0.1, 0.05, 0.0, -0.2, 0.4])
    qd = np.linspace(-1, 1, 8)
    expected = plant.EvalTimeDerivatives(fixed_context(plant, q, qd)).CopyToVector()
    ad = plant.ToAutoDiffXd()
    from pydrake.autodiffutils import AutoDiffXd

    assert isinstance(ad, PccPlant_[AutoDiffXd])
    context = ad.CreateDefaultContext()
    context.SetContinuousState(np.concatenate([q, qd]))
    ad.GetInputPort("tau").FixValue(context, np.zeros(8))
    from pydrake.autodiffutils import ExtractValue

    np.testing.assert_allclose(
        ExtractValue(ad.EvalTimeDerivatives(context).CopyToVector()).ravel(), expected, atol=1e-10
    )
    symbolic = plant.ToSymbolic()
    assert symbolic.num_continuous_states() == 16


@pytest.mark.parametrize("dynamics", ["multibody", "newton_euler", "euler_lagrange"])
def test_symbolic_plant_evaluates_like_float(model, dynamics):
    from pydrake.symbolic import Evaluate

    plant = PccPlant(model, dynamics)
    q = np.array([0.1, 0.2, 0.3, -0.1, 0.05, 0.0, -0.2, 0.4])
    expected = plant.EvalTimeDerivatives(fixed_context(plant, q)).CopyToVector()
    sym = plant.ToSymbolic()
    context = sym.CreateDefaultContext()
    context.SetContinuousState(np.concatenate([q, np.zeros(8)]))
    sym.GetInputPort("tau").FixValue(context, np.zeros(8))
    value = Evaluate(sym.EvalTimeDerivatives(context).CopyToVector().reshape(-1, 1)).ravel()
    np.testing.assert_allclose(value, expected, atol=1e-10)


def test_linearize_at_equilibrium_matches_finite_differences(model):
    plant = PccPlant(model)
    context = fixed_context(plant, np.zeros(8))
    linear = Linearize(
        plant,
        context,
        input_port_index=plant.GetInputPort("tau").get_index(),
        output_port_index=OutputPortSelection.kNoOutput,
    )
    A, B = linear.A(), linear.B()
    h = 1e-6
    for k in (0, 5, 9, 14):
        dx = np.zeros(16)
        dx[k] = h
        c_plus, c_minus = (
            fixed_context(plant, dx[:8], dx[8:]),
            fixed_context(plant, -dx[:8], -dx[8:]),
        )
        fd = (
            plant.EvalTimeDerivatives(c_plus).CopyToVector()
            - plant.EvalTimeDerivatives(c_minus).CopyToVector()
        ) / (2 * h)
        np.testing.assert_allclose(A[:, k], fd, atol=1e-4, rtol=1e-6)
    np.testing.assert_allclose(B[8:], np.linalg.inv(model.mass_matrix(np.zeros(8))), rtol=1e-10)
    assert np.linalg.eigvals(A).real.max() < 0  # hanging straight pose is stable


def energy_trace(model, q0, duration, scheme, accuracy):
    builder = DiagramBuilder()
    plant = builder.AddSystem(PccPlant(model))
    logger = LogVectorOutput(plant.GetOutputPort("state"), builder, 0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme=scheme, accuracy=accuracy, max_step_size=0.01), simulator
    )
    context = simulator.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(context)
    plant.set_configuration(pc, q0)
    plant.GetInputPort("tau").FixValue(pc, np.zeros(model.nq))
    simulator.AdvanceTo(duration)
    x = logger.FindLog(context).data().T
    return np.array(
        [
            model.kinetic_energy(xi[: model.nq], xi[model.nq :])
            + model.potential_energy(xi[: model.nq])
            for xi in x
        ]
    )


def test_energy_is_conserved_without_damping_and_decays_with_it():
    undamped = PccModel([replace(s, b_u=0.0, b_v=0.0) for s in OCTARM_CH3])
    q0 = np.array([0.3, -0.2, 0.4, 0.1, -0.5, 0.3, 0.2, 0.6])
    energy = energy_trace(undamped, q0, 0.5, "runge_kutta5", 1e-9)
    swing = np.ptp(energy)
    assert swing < 1e-6 * abs(energy[0]) + 1e-9
    damped = energy_trace(PccModel(OCTARM_CH3), q0, 1.0, "radau3", 1e-7)
    assert np.all(np.diff(damped) <= 1e-9)
    assert damped[-1] < damped[0] - 0.1 * abs(damped[0] - damped.min())


@pytest.mark.parametrize("time_step", [0.002, 0.0])
def test_largest_inputs_stay_finite_and_bad_ones_raise_a_simulation_error(time_step):
    """The issue's example: 60 on every coordinate of the 3-section extensible OctArm made the 2 ms
    discrete plant NaN within 20 ms and end the process; now it stays finite like the continuous
    plant, and a NaN state or input raises SimulationError (a ValueError) with the time."""
    from pydrake.autodiffutils import AutoDiffXd
    from pydrake.systems.analysis import Simulator

    from continuum_drake.errors import SimulationError
    from continuum_drake.params import OCTARM

    model3 = PccModel(OCTARM, 2, extensible=True)
    plant = PccPlant(model3, time_step=time_step)
    context = plant.CreateDefaultContext()
    plant.GetInputPort("tau").FixValue(context, np.full(model3.nq, 60.0))
    Simulator(plant, context).AdvanceTo(0.5)
    x = plant.GetOutputPort("state").Eval(context)
    assert np.all(np.isfinite(x))
    context.SetTime(0.0)
    plant.set_configuration(context, model3.rest_q)
    plant.GetInputPort("tau").FixValue(context, np.full(model3.nq, np.nan))
    with pytest.raises(SimulationError, match="'tau' is not finite at t = 0"):
        Simulator(plant, context).AdvanceTo(0.01)
    ad = plant.ToAutoDiffXd()  # the checks hold for every scalar type
    ad_context = ad.CreateDefaultContext()
    ad.GetInputPort("tau").FixValue(ad_context, [AutoDiffXd(np.nan)] * model3.nq)
    with pytest.raises(SimulationError, match="'tau'"):
        if time_step > 0:
            ad.EvalUniquePeriodicDiscreteUpdate(ad_context)
        else:
            ad.EvalTimeDerivatives(ad_context)


@pytest.mark.parametrize("segments, placement", [(2, "base"), (4, "midpoint")])
def test_the_derivative_hot_path_equals_the_general_one(segments, placement):
    """The float derivative's fast path (springs and dampers as one product, the internal plant's
    derivatives taken whole) against the general path, at random states and inputs; and its
    checks still name a non-finite port."""
    from continuum_drake.params import OCTARM
    from continuum_drake.pcc import PccModel, PccPlant

    model = PccModel(OCTARM[:2], segments, joint_placement=placement)
    plant = PccPlant(model, dynamics="multibody")
    assert plant._fast_derivatives
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = rng.uniform(-0.4, 0.4, model.nq), rng.normal(size=model.nq)
        tau, external = rng.normal(size=model.nq), rng.normal(size=model.nq)
        plant.GetInputPort("tau").FixValue(context, tau)
        plant.GetInputPort("external_forces").FixValue(context, external)
        context.SetContinuousState(np.concatenate([q, qd]))
        fast = plant.EvalTimeDerivatives(context).CopyToVector()
        general = np.concatenate([qd, plant.accelerations(q, qd, tau + external)])
        np.testing.assert_allclose(fast, general, rtol=1e-12, atol=1e-12 * np.abs(general).max())
    plant.GetInputPort("external_forces").FixValue(context, np.full(model.nq, np.nan))
    with pytest.raises(ValueError, match="external_forces"):
        plant.EvalTimeDerivatives(context)


def test_the_multibody_scratch_lives_in_each_context_and_its_clones():
    """PccPlant keeps the internal plant's context in a cache entry: a context, its Clone() and
    a second context give the same derivatives in any order, and accelerations() agrees with a
    context lent or without one."""
    model = PccModel(OCTARM, 2, extensible=False)
    plant = PccPlant(model, dynamics="multibody")
    rng = np.random.default_rng(3)
    contexts = []
    for _ in range(2):
        context = plant.CreateDefaultContext()
        plant.get_input_port(0).FixValue(context, rng.normal(0.0, 0.2, model.nq))
        plant.get_input_port(1).FixValue(context, np.zeros(model.nq))
        plant.set_configuration(
            context, rng.normal(0.0, 0.3, model.nq), rng.normal(0.0, 0.3, model.nq)
        )
        contexts.append(context)
    alone = [plant.EvalTimeDerivatives(c).CopyToVector() for c in contexts]
    clone = contexts[0].Clone()
    interleaved = [
        plant.EvalTimeDerivatives(c).CopyToVector() for c in (contexts[1], clone, contexts[0])
    ]
    np.testing.assert_array_equal(interleaved[0], alone[1])
    np.testing.assert_array_equal(interleaved[1], alone[0])
    np.testing.assert_array_equal(interleaved[2], alone[0])
    q, qd = rng.normal(0.0, 0.3, model.nq), rng.normal(0.0, 0.3, model.nq)
    tau = rng.normal(0.0, 0.2, model.nq)
    np.testing.assert_allclose(
        plant.accelerations(q, qd, tau, contexts[0]),
        plant.accelerations(q, qd, tau),
        rtol=0,
        atol=1e-12,
    )
