"""OctArm slave: muscle actuation, configuration controller, planar contact, closed loop."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from continuum_drake.kinematics import tendon_jacobian, tendon_lengths
from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.slave import (
    MuscleParams,
    PlanarSurface,
    SlaveController,
    SlaveControllerParams,
    SurfaceParams,
    make_muscle_actuation,
    make_pressure_saturation,
    muscle_to_generalized,
)

MODEL = PccModel(OCTARM, 2, extensible=True, gravity=(0, 0, 0))
MUSCLES = MuscleParams()


def test_muscle_forces_map_through_the_tendon_jacobian_transpose():
    A = muscle_to_generalized(MODEL)
    F = np.array([10.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0])
    tau = A @ F
    section = tendon_jacobian(OCTARM[0].d).T @ F[:3]  # (tau_U, tau_V, tau_s)
    np.testing.assert_allclose(tau[MODEL.u_index[:2]], section[0])
    np.testing.assert_allclose(tau[MODEL.v_index[:2]], section[1])
    assert tau[MODEL.s_index[0]] == pytest.approx(section[2])
    assert section[1] < 0 and section[2] > 0  # muscle 1 on +x pushes: bends towards -x, extends
    actuation = make_muscle_actuation(MODEL)
    context = actuation.CreateDefaultContext()
    actuation.get_input_port(0).FixValue(context, np.full(9, MUSCLES.p_rest))
    np.testing.assert_allclose(actuation.get_output_port(0).Eval(context), 0.0, atol=1e-12)
    actuation.get_input_port(0).FixValue(context, np.full(9, MUSCLES.p_max))
    tau = actuation.get_output_port(0).Eval(context)
    np.testing.assert_allclose(tau[MODEL.s_index], 3 * np.array(MUSCLES.max_force))
    np.testing.assert_allclose(tau[MODEL.u_index], 0.0, atol=1e-9)
    saturation = make_pressure_saturation(MODEL)
    c = saturation.CreateDefaultContext()
    saturation.get_input_port(0).FixValue(c, np.linspace(-1e5, 1e6, 9))
    out = saturation.get_output_port(0).Eval(c)
    assert out.min() == 0.0 and out.max() == MUSCLES.p_max


def controller_context(command, lengths, age=0.0):
    controller = SlaveController(MODEL)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("command").FixValue(context, command)
    controller.GetInputPort("command_age").FixValue(context, [age])
    controller.GetInputPort("muscle_lengths").FixValue(context, lengths)
    return controller, context


def update(system, context):
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context).Clone())


def test_controller_error_and_pressures():
    command = np.array([0.2, -0.1, 0.2, 0.0, 0.0, 0.19, 0.0, 0.3, 0.18])
    rest = np.concatenate([tendon_lengths(0, 0, s.length, s.d) for s in OCTARM])
    controller, context = controller_context(command, rest)
    update(controller, context)
    expected = np.concatenate([tendon_lengths(*command[3 * i: 3 * i + 3], s.d) for i, s in enumerate(OCTARM)]) - rest
    np.testing.assert_allclose(controller.GetOutputPort("error").Eval(context), expected, atol=1e-15)
    p = controller.GetOutputPort("pressures").Eval(context)
    assert p.min() >= 0 and p.max() <= MUSCLES.p_max
    np.testing.assert_allclose(p[3:6], MUSCLES.p_rest, atol=1e-6)  # middle: at rest, no command
    assert controller.GetOutputPort("watchdog").Eval(context)[0] == 0.0


def test_watchdog_holds_the_last_fresh_command():
    rest = np.concatenate([tendon_lengths(0, 0, s.length, s.d) for s in OCTARM])
    first = np.array([0.2, 0.0, 0.19] * 3)
    controller, context = controller_context(first, rest, age=0.1)
    update(controller, context)
    controller.GetInputPort("command").FixValue(context, np.array([-0.5, 0.0, 0.19] * 3))
    controller.GetInputPort("command_age").FixValue(context, [0.6])  # stale
    update(controller, context)
    assert controller.GetOutputPort("watchdog").Eval(context)[0] == 1.0
    held = context.get_discrete_state(0).get_value()[:9]
    np.testing.assert_allclose(held, first)
    with pytest.raises(ValueError, match="watchdog_timeout"):
        SlaveControllerParams(watchdog_timeout=0.0)
    with pytest.raises(ValueError, match="extensible"):
        SlaveController(PccModel(OCTARM[:1], 2))


def test_surface_pushes_out_only_penetrating_points_and_does_virtual_work():
    surface = PlanarSurface(MODEL, SurfaceParams(normal=(-1.0, 0.0, 0.0), stiffness=1000.0, damping=0.0))
    context = surface.CreateDefaultContext()
    q = MODEL.default_q()
    q[MODEL.v_index[4]] = 0.3  # distal bends towards +x: into the solid
    surface.GetInputPort("state").FixValue(context, np.concatenate([q, np.zeros(MODEL.nq)]))
    tau = surface.GetOutputPort("generalized_force").Eval(context)
    tips = MODEL.backbone_points(q)[1:]
    depth = np.maximum(tips[:, 0], 0.0)
    assert surface.GetOutputPort("contact_force").Eval(context)[0] == pytest.approx(1000.0 * depth.sum(), rel=1e-9)
    # Virtual work: tau . dq equals the sum of contact force . displacement of the points.
    dq = np.random.default_rng(0).standard_normal(MODEL.nq) * 1e-7
    moved = MODEL.backbone_points(q + dq)[1:]
    work = sum(1000.0 * depth[k] * -(moved[k, 0] - tips[k, 0]) for k in range(len(tips)))
    assert tau @ dq == pytest.approx(work, rel=1e-5)
    assert tau[MODEL.v_index[4]] < 0  # pushes the bend back out
    straight = MODEL.default_q()
    surface.GetInputPort("state").FixValue(context, np.concatenate([straight, np.zeros(MODEL.nq)]))
    np.testing.assert_allclose(surface.GetOutputPort("generalized_force").Eval(context), 0.0)
    with pytest.raises(ValueError, match="normal"):
        SurfaceParams(normal=(1.0, 1.0, 0.0))


@pytest.mark.parametrize("time_step", [0.0, 0.002])
def test_closed_loop_tracks_a_constant_command(time_step):
    builder = DiagramBuilder()
    plant = builder.AddSystem(PccPlant(MODEL, time_step=time_step))
    controller = builder.AddSystem(SlaveController(MODEL))
    saturation = builder.AddSystem(make_pressure_saturation(MODEL))
    muscles = builder.AddSystem(make_muscle_actuation(MODEL))
    command = np.array([0.3, -0.2, 0.2, 0.0, 0.5, 0.18, -0.4, 0.6, 0.2])
    source = builder.AddSystem(ConstantVectorSource(command))
    age = builder.AddSystem(ConstantVectorSource([0.0]))
    builder.Connect(source.get_output_port(0), controller.GetInputPort("command"))
    builder.Connect(age.get_output_port(0), controller.GetInputPort("command_age"))
    builder.Connect(plant.GetOutputPort("tendon_lengths"), controller.GetInputPort("muscle_lengths"))
    builder.Connect(controller.GetOutputPort("pressures"), saturation.get_input_port(0))
    builder.Connect(saturation.get_output_port(0), muscles.get_input_port(0))
    builder.Connect(muscles.get_output_port(0), plant.GetInputPort("tau"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    if time_step == 0:
        from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig

        ApplySimulatorConfig(SimulatorConfig(integration_scheme="radau3", accuracy=1e-4, max_step_size=0.004), simulator)
    simulator.AdvanceTo(4.0)
    bends = plant.GetOutputPort("section_bends").Eval(plant.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(bends, command, atol=5e-3)  # spring feedforward + PD: small error
