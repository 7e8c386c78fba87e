"""The Tendril as the teleoperation slave: the command interface's fail-safe rules, slew limit
and error, the loop built and run with it, and the configuration's rules."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from continuum_drake.errors import SimulationError
from continuum_drake.experiments.teleoperation import experiment_config
from continuum_drake.kinematics import block_tendon_jacobian
from continuum_drake.robot import RobotConfig
from continuum_drake.slave import SlaveControllerParams
from continuum_drake.teleop import MakeTeleoperation, TeleopConfig
from continuum_drake.teleop.tendril_slave import TendrilCommandInterface
from continuum_drake.tendons import TendonDrive, TendrilConfig

TENDRIL = RobotConfig(preset="tendril3", segments_per_section=4)
MODEL = TendrilConfig(robot=TENDRIL).model()


def _interface_run(command, age, estimate, seconds=0.2, rate=250.0, max_bend_rate=2.0):
    interface = TendrilCommandInterface(MODEL, rate, 0.05, max_bend_rate)
    context = interface.CreateDefaultContext()
    interface.GetInputPort("command").FixValue(context, command)
    interface.GetInputPort("command_age").FixValue(context, [age])
    interface.GetInputPort("estimated_bends").FixValue(context, estimate)
    simulator = Simulator(interface, context)
    simulator.AdvanceTo(seconds)
    return interface, context, simulator


def test_fresh_commands_are_followed_at_the_slew_limit_and_the_error_is_per_cable():
    command = np.array([0.3, -0.2, 0.4, 0.0, 0.1, 0.4, 0.0, 0.0, 0.4])
    estimate = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    interface, context, _ = _interface_run(command, 0.01, estimate, seconds=0.1)
    bends = interface.GetOutputPort("bends").Eval(context)
    # 25 updates (t = 0 ... 0.096 s) of at most 2 rad/s / 250 Hz = 8 mrad each
    assert abs(bends[0] - 25 * 0.008) < 1e-9 and abs(bends[1] + 0.2) < 1e-9
    interface, context, _ = _interface_run(command, 0.01, estimate, seconds=1.0)
    held = interface.GetOutputPort("bends").Eval(context)
    np.testing.assert_allclose(held, command.reshape(3, 3)[:, :2].reshape(-1))
    error = interface.GetOutputPort("error").Eval(context)
    difference = (held - estimate).reshape(3, 2)
    expected = block_tendon_jacobian([s.d for s in MODEL.sections]) @ np.column_stack(
        [difference, np.zeros(3)]
    ).reshape(-1)
    np.testing.assert_allclose(error, expected)
    assert interface.GetOutputPort("watchdog").Eval(context)[0] == 0.0
    held_command = interface.GetOutputPort("held_command").Eval(context)
    np.testing.assert_allclose(held_command[2::3], [s.length for s in MODEL.sections])


@pytest.mark.parametrize("age", [np.nan, -0.01, 0.2, np.inf])
def test_stale_or_unknown_commands_are_never_applied(age):
    command = np.full(9, 0.3)
    interface, context, _ = _interface_run(command, age, np.zeros(6))
    assert not interface.GetOutputPort("bends").Eval(context).any()
    assert interface.GetOutputPort("watchdog").Eval(context)[0] == 1.0


def test_a_non_finite_command_is_stale_and_a_non_finite_estimate_raises():
    command = np.full(9, 0.3)
    command[4] = np.nan
    interface, context, _ = _interface_run(command, 0.0, np.zeros(6))
    assert interface.GetOutputPort("watchdog").Eval(context)[0] == 1.0
    with pytest.raises(SimulationError, match="estimated_bends"):
        _interface_run(np.zeros(9), 0.0, np.full(6, np.nan))


def test_the_loop_runs_with_the_tendril_slave():
    config = experiment_config(
        "unknown_obstacle",
        0.05,
        duration=3.0,
        slave="tendril",
        robot=TENDRIL,
        tendons=TendonDrive(control="displacement"),
    )
    diagram = MakeTeleoperation(config)
    names = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert {"slave_state", "tensions", "motor_positions", "contact_force", "watchdog"} <= names
    assert "pressures" not in names
    simulator = Simulator(diagram)
    simulator.AdvanceTo(3.0)
    context = simulator.get_context()
    bends = diagram.GetOutputPort("slave_section_bends").Eval(context)
    forces = diagram.GetOutputPort("cable_forces").Eval(context)
    assert np.all(np.isfinite(bends)) and np.all(np.isfinite(forces))
    assert diagram.GetOutputPort("watchdog").Eval(context)[0] == 0.0
    # the slave follows the master's distal sweep, which has started by 2 s
    command = diagram.GetOutputPort("slave_command").Eval(context)
    assert np.abs(command[6:8]).max() > 0.05 and np.abs(bends[4:6]).max() > 0.02


def test_the_configuration_names_what_a_tendril_slave_cannot_have():
    with pytest.raises(ValueError, match="robot"):
        TeleopConfig(slave="tendril")  # the OctArm is extensible
    with pytest.raises(ValueError, match="channel"):
        experiment_config("unknown_obstacle", 0.1, slave="tendril", robot=TENDRIL, channel="wave")
    with pytest.raises(ValueError, match="sensing"):
        TeleopConfig(slave="tendril", robot=TENDRIL, sensing="estimated")
    with pytest.raises(ValueError, match="robot"):
        TeleopConfig(robot=TENDRIL)  # the OctArm's loop
    with pytest.raises(ValueError, match="slave"):
        TeleopConfig(slave="octopus")
    with pytest.raises(ValueError, match="slave_controller"):
        TeleopConfig(
            slave="tendril", robot=TENDRIL, slave_controller=SlaveControllerParams(law="mpc")
        )


@pytest.mark.parametrize(
    "drive",
    [
        TendonDrive(feedforward="reaction_cancelling"),
        TendonDrive(law="mpc"),
    ],
    ids=["reaction_cancelling", "mpc"],
)
def test_the_teleoperated_tendril_runs_a_model_based_law_on_its_tendons_estimate(drive):
    """tendons.law / tendons.feedforward select the Tendril slave's model-based controller; it
    reads the TendonStateEstimator (sensing "tendons") and the loop follows the master."""
    config = experiment_config(
        "unknown_obstacle", 0.05, duration=3.0, slave="tendril", robot=TENDRIL, tendons=drive
    )
    diagram = MakeTeleoperation(config)
    names = {s.get_name() for s in diagram.GetSystems()}
    assert "tendon_state_estimator" in names
    expected = "predictive_controller" if drive.law == "mpc" else drive.feedforward
    assert expected in names
    simulator = Simulator(diagram)
    simulator.AdvanceTo(3.0)
    context = simulator.get_context()
    bends = diagram.GetOutputPort("slave_section_bends").Eval(context)
    tensions = diagram.GetOutputPort("tensions").Eval(context)
    assert np.all(np.isfinite(bends)) and np.all(tensions >= drive.controller.pretension - 1e-9)
    assert np.all(tensions <= drive.controller.max_tension + 1e-9)
    command = diagram.GetOutputPort("slave_command").Eval(context)
    assert np.abs(command[6:8]).max() > 0.05 and np.abs(bends[4:6]).max() > 0.02


def test_the_tendon_drive_names_a_law_it_cannot_run():
    with pytest.raises(ValueError, match="tendons.law 'mpc'.*control 'tension'"):
        TendonDrive(law="mpc", control="displacement")
    with pytest.raises(ValueError, match="tendons.feedforward"):
        TendonDrive(feedforward="gravity")
    with pytest.raises(ValueError, match="tendons.sensing"):
        TendonDrive(sensing="camera")
