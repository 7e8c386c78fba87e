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


NO_SLEW = {"max_bend_rate": 1e7, "max_axial_rate": 1e7}  # validation.RATE_RANGE's top
"""The slew limit lifted, for the tests of the control law, the watchdog and the re-engagement
ramp (``test_a_valid_command_cannot_step_the_arm_the_slew_limit_always_holds`` tests it)."""


def controller_context(command, lengths, age=0.0):
    controller = SlaveController(MODEL, params=SlaveControllerParams(**NO_SLEW))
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
    expected = (
        np.concatenate(
            [tendon_lengths(*command[3 * i : 3 * i + 3], s.d) for i, s in enumerate(OCTARM)]
        )
        - rest
    )
    np.testing.assert_allclose(
        controller.GetOutputPort("error").Eval(context), expected, atol=1e-15
    )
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
    with pytest.raises(ValueError, match="watchdog_margin"):
        SlaveControllerParams(watchdog_margin=0.0)
    with pytest.raises(ValueError, match="watchdog_timeout"):
        SlaveController(MODEL, watchdog_timeout=-1.0)
    with pytest.raises(ValueError, match="extensible"):
        SlaveController(PccModel(OCTARM[:1], 2))


@pytest.mark.parametrize("placement", ["base", "midpoint"])
def test_surface_pushes_out_only_penetrating_points_and_does_virtual_work(placement):
    MODEL = PccModel(OCTARM, 2, extensible=True, gravity=(0, 0, 0), joint_placement=placement)
    surface = PlanarSurface(
        MODEL, SurfaceParams(normal=(-1.0, 0.0, 0.0), stiffness=1000.0, damping=0.0)
    )
    context = surface.CreateDefaultContext()
    q = MODEL.default_q()
    q[MODEL.v_index[4]] = 0.3  # distal bends towards +x: into the solid
    surface.GetInputPort("state").FixValue(context, np.concatenate([q, np.zeros(MODEL.nq)]))
    tau = surface.GetOutputPort("generalized_force").Eval(context)
    tips = MODEL.backbone_points(q)[1:]
    depth = np.maximum(tips[:, 0], 0.0)
    assert surface.GetOutputPort("contact_force").Eval(context)[0] == pytest.approx(
        1000.0 * depth.sum(), rel=1e-9
    )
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
    builder.Connect(
        plant.GetOutputPort("tendon_lengths"), controller.GetInputPort("muscle_lengths")
    )
    builder.Connect(controller.GetOutputPort("pressures"), saturation.get_input_port(0))
    builder.Connect(saturation.get_output_port(0), muscles.get_input_port(0))
    builder.Connect(muscles.get_output_port(0), plant.GetInputPort("tau"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    if time_step == 0:
        from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig

        ApplySimulatorConfig(
            SimulatorConfig(integration_scheme="radau3", accuracy=1e-4, max_step_size=0.004),
            simulator,
        )
    simulator.AdvanceTo(4.0)
    bends = plant.GetOutputPort("section_bends").Eval(
        plant.GetMyContextFromRoot(simulator.get_context())
    )
    np.testing.assert_allclose(bends, command, atol=5e-3)  # spring feedforward + PD: small error


def _scalar_controller(scalar, params=SlaveControllerParams(**NO_SLEW)):
    controller = SlaveController(MODEL, params=params)
    return controller if scalar == "float" else controller.ToAutoDiffXd()


def _fix(controller, context, command, age, lengths):
    from pydrake.autodiffutils import AutoDiffXd

    from continuum_drake.slave import SlaveController_

    def typed(x):
        x = np.asarray(x, dtype=float)
        return (
            np.array([AutoDiffXd(v) for v in x])
            if isinstance(controller, SlaveController_[AutoDiffXd])
            else x
        )

    controller.GetInputPort("command").FixValue(context, typed(command))
    controller.GetInputPort("command_age").FixValue(context, typed([age]))
    controller.GetInputPort("muscle_lengths").FixValue(context, typed(lengths))


def _held(controller, context):
    from continuum_drake._scalar import values

    x = values(context.get_discrete_state(controller.controller_state).CopyToVector())
    layout = controller.state_layout()
    return x[layout["command"]], x[layout["watchdog"]][0], x[layout["reengaging"]][0]


@pytest.mark.parametrize("scalar", ["float", "autodiff"])
@pytest.mark.parametrize(
    "age, bad_command",
    [(np.nan, False), (-0.01, False), (np.inf, False), (-np.inf, False), (0.1, True)],
)
def test_unknown_age_or_non_finite_command_is_stale(scalar, age, bad_command):
    """Fail safe: a NaN, infinite or negative age, or a non-finite command, trips the watchdog
    and the last good command is held; a bad packet never raises."""
    rest = np.concatenate([tendon_lengths(0, 0, s.length, s.d) for s in OCTARM])
    controller = _scalar_controller(scalar)
    context = controller.CreateDefaultContext()
    first = np.array([0.2, 0.0, 0.19] * 3)
    _fix(controller, context, first, 0.1, rest)
    update(controller, context)
    held, watchdog, _ = _held(controller, context)
    np.testing.assert_array_equal(held, first)
    assert watchdog == 0.0
    bad = np.array([-0.5, 0.0, 0.19] * 3)
    if bad_command:
        bad[4] = np.nan
    _fix(controller, context, bad, age, rest)
    update(controller, context)
    held, watchdog, reengaging = _held(controller, context)
    np.testing.assert_array_equal(held, first)
    assert watchdog == 1.0 and reengaging == 1.0
    pressures = np.asarray(controller.GetOutputPort("pressures").Eval(context))
    from continuum_drake._scalar import all_finite

    assert all_finite(pressures)
    # The slave's own measurement is no packet: non-finite muscle lengths still raise.
    _fix(controller, context, first, 0.1, np.where(np.arange(9) == 2, np.nan, rest))
    with pytest.raises(ValueError, match="muscle_lengths"):
        update(controller, context)


def test_reengages_with_a_bounded_ramp_after_a_trip():
    params = SlaveControllerParams(reengage_rate=1.0, reengage_axial_rate=0.05, **NO_SLEW)
    rest = np.concatenate([tendon_lengths(0, 0, s.length, s.d) for s in OCTARM])
    controller = SlaveController(MODEL, params=params)
    context = controller.CreateDefaultContext()
    first = np.array([0.0, 0.0, 0.19] * 3)
    _fix(controller, context, first, 0.0, rest)
    update(controller, context)
    _fix(controller, context, first, 0.7, rest)  # stale: trips
    update(controller, context)
    assert _held(controller, context)[1:] == (1.0, 1.0)
    new = np.array([0.3, -0.2, 0.2, 0.0, 0.05, 0.19, -0.1, 0.0, 0.185])
    _fix(controller, context, new, 0.1, rest)
    step = np.tile([1.0, 1.0, 0.05], 3) / params.rate
    held = first
    updates = int(np.ceil((np.abs(new - first) / step).max() - 1e-9))
    for k in range(updates):
        update(controller, context)
        moved, watchdog, reengaging = _held(controller, context)
        assert watchdog == 0.0
        np.testing.assert_allclose(moved, held + np.clip(new - held, -step, step), atol=1e-15)
        assert reengaging == (1.0 if k < updates - 1 else 0.0)
        held = moved
    np.testing.assert_array_equal(held, new)
    # Caught up: commands apply at once again, however far they jump.
    jump = new + np.tile([0.2, 0.0, 0.0], 3)
    _fix(controller, context, jump, 0.1, rest)
    update(controller, context)
    np.testing.assert_array_equal(_held(controller, context)[0], jump)
    for name in ("reengage_rate", "reengage_axial_rate"):
        for value in (0.0, -1.0, float("nan")):
            with pytest.raises(ValueError, match=name):
                SlaveControllerParams(**{name: value})


def test_planar_surface_autodiff_matches_float():
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

    surface = PlanarSurface(
        MODEL, SurfaceParams(normal=(-1.0, 0.0, 0.0), stiffness=1000.0, damping=20.0)
    )
    ad = surface.ToAutoDiffXd()
    q = MODEL.default_q()
    q[MODEL.v_index[0]] = -0.05  # the base bends away from the plane: only distal points touch,
    q[MODEL.v_index[4]] = 0.4  # ... well inside it (the force is smooth there)
    x = np.concatenate([q, np.full(MODEL.nq, 0.01)])
    context, ad_context = surface.CreateDefaultContext(), ad.CreateDefaultContext()
    surface.GetInputPort("state").FixValue(context, x)
    ad.GetInputPort("state").FixValue(ad_context, InitializeAutoDiff(x).ravel())
    for port in ("generalized_force", "contact_force"):
        value = surface.GetOutputPort(port).Eval(context)
        ad_value = np.asarray(ad.GetOutputPort(port).Eval(ad_context))
        np.testing.assert_allclose([v.value() for v in ad_value], value, rtol=1e-12, atol=1e-12)
    total = ad.GetOutputPort("contact_force").Eval(ad_context)[0]
    assert total.value() > 1.0
    step, e = 1e-7, np.eye(x.size)
    numeric = [
        (surface_total(surface, x + step * e[i]) - surface_total(surface, x - step * e[i]))
        / (2 * step)
        for i in range(x.size)
    ]
    np.testing.assert_allclose(ExtractGradient(np.array([total]))[0], numeric, rtol=1e-5, atol=1e-4)


def surface_total(surface, x):
    context = surface.CreateDefaultContext()
    surface.GetInputPort("state").FixValue(context, x)
    return surface.GetOutputPort("contact_force").Eval(context)[0]


def test_teleoperation_autodiff_contact_force_equals_float():
    """``MakeTeleoperation(...).ToAutoDiffXd()`` simulates with the slave pressed into the plane."""
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
    from pydrake.systems.analysis import Simulator_

    from continuum_drake.experiments.teleoperation import experiment_config
    from continuum_drake.teleop import MakeTeleoperation

    diagram = MakeTeleoperation(experiment_config("unknown_obstacle", 0.1))
    q = MODEL.default_q()
    q[MODEL.v_index[4]] = 0.3
    x = np.concatenate([q, np.zeros(MODEL.nq)])
    forces = []
    for system, scalar, x0 in (
        (diagram, float, x),
        (diagram.ToAutoDiffXd(), AutoDiffXd, InitializeAutoDiff(x).ravel()),
    ):
        context = system.CreateDefaultContext()
        plant = system.GetSubsystemByName("octarm")
        plant.GetMyMutableContextFromRoot(context).SetDiscreteState(plant.x_state, x0)
        Simulator_[scalar](system, context).AdvanceTo(0.006)
        forces.append(system.GetOutputPort("contact_force").Eval(context)[0])
    value, ad_value = forces
    assert value > 1.0  # in contact
    assert ad_value.value() == pytest.approx(value, rel=1e-12, abs=1e-12)
    gradient = ExtractGradient(np.array([ad_value]))
    assert (
        np.all(np.isfinite(gradient)) and np.abs(gradient).max() > 0
    )  # derivatives through the contact


def test_a_valid_command_cannot_step_the_arm_the_slew_limit_always_holds():
    """A fresh, valid command 6.2 rad away is followed at max_bend_rate, not in one update."""
    params = SlaveControllerParams()
    controller = SlaveController(MODEL, params=params)
    context = controller.CreateDefaultContext()
    rest = np.concatenate([[0.0, 0.0, s.length] for s in MODEL.sections])
    controller.GetInputPort("muscle_lengths").FixValue(context, controller._J_block @ rest)
    controller.GetInputPort("command_age").FixValue(context, [0.0])
    jump = rest.copy()
    jump[6] = 6.2  # the distal section's U, within max_bend
    controller.GetInputPort("command").FixValue(context, jump)
    held = controller.GetOutputPort("held_command")
    for k in range(1, 11):
        update(controller, context)
        assert held.Eval(context)[6] == pytest.approx(k * params.max_bend_rate / params.rate)
    assert controller.GetOutputPort("watchdog").Eval(context)[0] == 0.0
    small = rest.copy()
    small[6] = held.Eval(context)[6] + 0.01  # within one update's step: applied at once
    controller.GetInputPort("command").FixValue(context, small)
    update(controller, context)
    assert held.Eval(context)[6] == pytest.approx(small[6])
    with pytest.raises(ValueError, match="max_bend_rate"):
        SlaveControllerParams(max_bend_rate=0.0)


def test_a_real_time_program_sets_the_mpc_deadline_to_the_controller_period():
    from continuum_drake.control_settings import MpcParams
    from continuum_drake.experiments.distributed import DistributedConfig
    from continuum_drake.slave import SlaveControllerParams

    gains = SlaveControllerParams().for_real_time("mpc", "none")
    assert gains.law == "mpc" and gains.mpc.deadline == pytest.approx(1 / 250)
    given = SlaveControllerParams(mpc=MpcParams(deadline=0.002)).for_real_time("mpc", "none")
    assert given.mpc.deadline == 0.002  # a deadline given is kept
    assert SlaveControllerParams().for_real_time("pd", "adaptive").mpc.deadline is None
    teleop = DistributedConfig(law="mpc").teleop_config()
    assert teleop.slave_controller.mpc.deadline == pytest.approx(1 / 250)
    with pytest.raises(ValueError, match="feedforward"):
        DistributedConfig(law="mpc", feedforward="adaptive")
    with pytest.raises(ValueError, match="law"):
        DistributedConfig(law="lqr")
