"""``control.PredictiveController`` (5.2): its linearisation is Drake's
(``FirstOrderTaylorApproximation`` of the
continuous ``PccPlant``, AutoDiffXd through MultibodyPlant); its discretisation is the linear
ODE's solution; OSQP and Clarabel find the same plan; on the swept OctArm slave it tracks
better than the PD; a failed or late solve falls back to the PD's pressures; its pressures stay
in the box and the rate limit; bad input is named."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.primitives import FirstOrderTaylorApproximation
from scipy.integrate import solve_ivp

from continuum_drake.control import PredictiveController
from continuum_drake.control.predictive import (
    MuscleInputs,
    discretised,
    linearised_dynamics,
    move_lengths,
)
from continuum_drake.control_settings import MpcParams
from continuum_drake.errors import SimulationError
from continuum_drake.experiments.model_based_control import sweep_tracking
from continuum_drake.params import HANGING, OCTARM
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.pcc.compiled import CompiledPccDynamics
from continuum_drake.slave import MuscleParams, SlaveControllerParams
from continuum_drake.teleop import TeleopConfig

MODEL = PccModel(OCTARM, 2, extensible=True, gravity=HANGING)
MUSCLES = MuscleParams()


def _state(rng):
    q = MODEL.rest_q + rng.normal(0.0, 0.3, MODEL.nq) * (MODEL.stiffness < 100)
    return np.concatenate([q, rng.normal(0.0, 0.5, MODEL.nq)])


def test_the_linearisation_is_drakes():
    from continuum_drake.slave import muscle_actuation_map

    D, y0 = muscle_actuation_map(MODEL, MUSCLES)
    plant = PccPlant(MODEL, dynamics="multibody")
    rng = np.random.default_rng(2)
    x = _state(rng)
    u = MUSCLES.p_rest + rng.uniform(-1e5, 1e5, 9)
    context = plant.CreateDefaultContext()
    context.SetContinuousState(x)
    plant.GetInputPort("tau").FixValue(context, D @ u + y0)
    plant.GetInputPort("external_forces").FixValue(context, np.zeros(MODEL.nq))
    drake = FirstOrderTaylorApproximation(
        plant,
        context,
        input_port_index=plant.GetInputPort("tau").get_index(),
        output_port_index=plant.GetOutputPort("state").get_index(),
    )
    A, B, f = linearised_dynamics(CompiledPccDynamics(MODEL), MuscleInputs(MODEL, MUSCLES), x, u)
    scale = np.abs(drake.A()).max()
    assert np.abs(A - drake.A()).max() < 1e-4 * scale
    np.testing.assert_allclose(B, drake.B() @ D, rtol=1e-8, atol=1e-9 * np.abs(B).max())
    # Drake's affine term is f(x0, u0) - A x0 - B u0.
    expected_f = drake.f0() + drake.A() @ x + drake.B() @ (D @ u + y0)
    np.testing.assert_allclose(f, expected_f, rtol=1e-7, atol=1e-7 * np.abs(f).max())


def test_the_discrete_step_solves_the_linear_ode():
    rng = np.random.default_rng(3)
    A = rng.normal(0.0, 1.0, (4, 4)) - 2.0 * np.eye(4)
    B, f = rng.normal(0.0, 1.0, (4, 2)), rng.normal(0.0, 1.0, 4)
    x0, u = rng.normal(0.0, 1.0, 4), rng.normal(0.0, 1.0, 2)
    Ad, Bd, cd = discretised(A, B, f, 0.3)
    solved = solve_ivp(lambda t, x: A @ x + B @ u + f, (0.0, 0.3), x0, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(Ad @ x0 + Bd @ u + cd, solved.y[:, -1], rtol=1e-8, atol=1e-9)


def test_move_blocking():
    assert move_lengths(10, 4) == [1, 2, 4, 3]
    assert move_lengths(10, 1) == [10] and move_lengths(3, 3) == [1, 1, 1]
    for horizon in range(1, 12):
        for moves in range(1, horizon + 1):
            lengths = move_lengths(horizon, moves)
            assert len(lengths) == moves and sum(lengths) == horizon and min(lengths) >= 1


def test_osqp_and_clarabel_find_the_same_plan():
    rng = np.random.default_rng(4)
    x = _state(rng)
    u = np.full(9, MUSCLES.p_rest)
    command = np.array([[0.6, -0.4, s.length * 1.02] for s in MODEL.sections]).ravel()
    plans = [
        PredictiveController(
            MODEL, MuscleInputs(MODEL, MUSCLES), params=MpcParams(solver=solver)
        ).plan(x, u, command)[0]
        for solver in ("osqp", "clarabel")
    ]
    assert plans[0] is not None and plans[1] is not None
    assert np.abs(plans[0] - plans[1]).max() < 1e-3 * MUSCLES.p_max


def test_it_tracks_the_sweep_better_than_the_pd():
    pd = sweep_tracking("none", duration=4.0, mass_scale=1.0)
    mpc = sweep_tracking("none", duration=4.0, mass_scale=1.0, law="mpc")
    assert mpc["mpc_fallback"].max() == 0.0
    assert mpc["tracking_rms_rad"] <= 0.6 * pd["tracking_rms_rad"], (
        mpc["tracking_rms_rad"],
        pd["tracking_rms_rad"],
    )
    p = mpc["pressures"]
    assert p.min() >= 0.0 and p.max() <= MUSCLES.p_max
    step = MpcParams().max_pressure_rate / SlaveControllerParams().rate
    assert np.abs(np.diff(p, axis=0)).max() <= step * (1 + 1e-9)


@pytest.mark.parametrize(
    "mpc, why",
    [(MpcParams(max_iterations=1), "failed"), (MpcParams(deadline=1e-6), "late")],
)
def test_a_failed_or_late_solve_falls_back_to_the_pd(mpc, why):
    base = TeleopConfig(surface=None)
    config = replace(base, slave_controller=replace(base.slave_controller, mpc=mpc))
    run = sweep_tracking("none", duration=1.0, mass_scale=1.0, law="mpc", config=config)
    pd = sweep_tracking("none", duration=1.0, mass_scale=1.0)
    assert run["mpc_fallback"][1:].min() == 1.0, why
    # The PD's pressures, through the same rate limit (which the PD alone does not have).
    assert abs(run["tracking_rms_rad"] - pd["tracking_rms_rad"]) < 0.2 * pd["tracking_rms_rad"]
    step = MpcParams().max_pressure_rate / SlaveControllerParams().rate
    assert np.abs(np.diff(run["pressures"], axis=0)).max() <= step * (1 + 1e-9)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="extensible"):
        MuscleInputs(PccModel(OCTARM, 2))
    with pytest.raises(ValueError, match="moves"):
        MpcParams(moves=20)
    with pytest.raises(ValueError, match="effort_weight"):
        MpcParams(effort_weight=0.0)
    with pytest.raises(ValueError, match="moves"):
        move_lengths(10, 0)
    with pytest.raises(ValueError, match="solver"):
        MpcParams(solver="gurobi")
    with pytest.raises(ValueError, match="law 'mpc'"):
        SlaveControllerParams(law="mpc", feedforward="adaptive")
    with pytest.raises(ValueError, match="law"):
        SlaveControllerParams(law="lqr")
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    builder = DiagramBuilder()
    mpc = builder.AddSystem(PredictiveController(MODEL, MuscleInputs(MODEL, MUSCLES)))
    state = np.concatenate([MODEL.rest_q, np.zeros(MODEL.nq)])
    state[2] = np.nan
    command = np.array([[0.0, 0.0, s.length] for s in MODEL.sections]).ravel()
    for name, value in (
        ("state", state),
        ("command", command),
        ("fallback_pressures", np.full(9, 3e5)),
    ):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(0), mpc.GetInputPort(name))
    with pytest.raises(SimulationError, match="'state'"):
        Simulator(builder.Build()).AdvanceTo(0.01)


def test_the_tendon_linearisation_is_drakes():
    from pydrake.systems.framework import DiagramBuilder

    from continuum_drake.tendons import TendonActuation, TendrilConfig
    from continuum_drake.tendons.routing import TendonGeometry, TendonRouting
    from continuum_drake.tendons.tension_inputs import TensionInputs

    config = TendrilConfig(routing=TendonRouting(friction=0.1))
    model = PccModel(config.model().sections, 2, gravity=HANGING)
    inputs = TensionInputs(TendonGeometry(model, config.routing), 0.5, 40.0)
    builder = DiagramBuilder()
    plant = builder.AddSystem(PccPlant(model, dynamics="multibody"))
    tendons = builder.AddSystem(TendonActuation(model, config.routing, "tension"))
    builder.Connect(plant.GetOutputPort("state"), tendons.GetInputPort("state"))
    builder.Connect(tendons.GetOutputPort("generalized_force"), plant.GetInputPort("tau"))
    builder.ExportInput(tendons.GetInputPort("tensions"), "tensions")
    builder.ExportInput(plant.GetInputPort("external_forces"), "external_forces")
    builder.ExportOutput(plant.GetOutputPort("state"), "state")
    diagram = builder.Build()
    rng = np.random.default_rng(5)
    q = 0.2 * rng.normal(size=model.nq)
    x = np.concatenate([q, 0.3 * rng.normal(size=model.nq)])
    u = rng.uniform(1.0, 10.0, inputs.size)
    context = diagram.CreateDefaultContext()
    context.SetContinuousState(x)
    diagram.GetInputPort("tensions").FixValue(context, u)
    diagram.GetInputPort("external_forces").FixValue(context, np.zeros(model.nq))
    drake = FirstOrderTaylorApproximation(
        diagram,
        context,
        input_port_index=diagram.GetInputPort("tensions").get_index(),
        output_port_index=diagram.GetOutputPort("state").get_index(),
    )
    A, B, f = linearised_dynamics(CompiledPccDynamics(model), inputs, x, u)
    assert np.abs(A - drake.A()).max() < 1e-4 * np.abs(drake.A()).max()
    assert np.abs(B - drake.B()).max() < 1e-4 * np.abs(drake.B()).max()
    np.testing.assert_allclose(
        f, drake.f0() + drake.A() @ x + drake.B() @ u, atol=1e-6 * np.abs(f).max()
    )


def test_the_tendril_mpc_holds_a_bend_within_its_tensions():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    from continuum_drake.experiments.tendril import HOLD_BENDS
    from continuum_drake.simulation import run_diagram
    from continuum_drake.tendons import AddTendrilSlave, TendrilConfig

    config = TendrilConfig(law="mpc", sensing="ground_truth")
    builder = DiagramBuilder()
    robot = AddTendrilSlave(builder, config)
    command = builder.AddSystem(ConstantVectorSource(np.array(HOLD_BENDS)))
    builder.Connect(command.get_output_port(), robot.command_input())
    period = 1.0 / config.controller.rate
    tensions = LogVectorOutput(robot.actuation.GetOutputPort("tensions"), builder, period)
    fallback = LogVectorOutput(robot.predictive.GetOutputPort("fallback"), builder, period)
    bends = LogVectorOutput(robot.plant.GetOutputPort("section_bends"), builder, period)
    run = run_diagram(builder.Build(), 1.5)
    context = run.simulator.get_context()
    t = tensions.FindLog(context).data().T
    assert t.min() >= config.controller.pretension - 1e-9
    assert t.max() <= config.controller.max_tension + 1e-9
    step = config.mpc.max_tension_rate / config.controller.rate
    assert np.abs(np.diff(t, axis=0)).max() <= step * (1 + 1e-6)
    assert fallback.FindLog(context).data().max() == 0.0
    final = bends.FindLog(context).data()[:, -1]
    assert np.abs(final - np.array(HOLD_BENDS)).max() < 0.05, (
        final
    )  # the TendonController alone is still settling


def test_the_tendril_mpc_is_configured_by_name():
    from continuum_drake.tendons import TendrilConfig

    with pytest.raises(ValueError, match="control 'tension'"):
        TendrilConfig(law="mpc", sensing="ground_truth", control="displacement")
    with pytest.raises(ValueError, match="sensing"):
        TendrilConfig(sensing="camera")
    with pytest.raises(ValueError, match="feedforward 'none'"):
        TendrilConfig(law="mpc", feedforward="adaptive")
    with pytest.raises(ValueError, match="feedforward 'reaction_cancelling'.*control 'tension'"):
        TendrilConfig(feedforward="reaction_cancelling", control="displacement")
    with pytest.raises(ValueError, match="feedforward"):
        TendrilConfig(feedforward="gravity")


def test_the_tendril_mpc_reads_the_tendons_state_estimate_unless_ground_truth_is_named():
    """sensing "tendons" (the default) puts a TendonStateEstimator between the load cells and
    encoders and the MPC; "ground_truth" wires the plant's state, by name."""
    from pydrake.systems.framework import DiagramBuilder

    from continuum_drake.tendons import AddTendrilSlave, TendrilConfig

    for sensing, source in (("tendons", "tendon_state_estimator"), ("ground_truth", "tendril")):
        builder = DiagramBuilder()
        robot = AddTendrilSlave(builder, TendrilConfig(law="mpc", sensing=sensing))
        assert (robot.estimator is not None) == (sensing == "tendons")
        diagram = builder.Build()
        state = robot.predictive.GetInputPort("state")
        feeders = {
            (out_sys.get_name(), out_port)
            for (in_sys, in_port), (out_sys, out_port) in diagram.connection_map().items()
            if in_sys is robot.predictive and in_port == state.get_index()
        }
        assert {name for name, _ in feeders} == {source}
