"""The ``sensing`` choice of the teleoperation and KMF configurations: with ``estimated``
every loop reads the estimators (no loop reads a simulated contact force or the plant's own
muscle lengths), and the choice is checked by name."""

from dataclasses import replace

import pytest
from pydrake.systems.framework import DiagramBuilder

from continuum_drake.config_io import load_config
from continuum_drake.experiments.kmf_tracking import line_path
from continuum_drake.experiments.teleoperation import experiment_config
from continuum_drake.kmf import KmfConfig, MakeKmfDiagram
from continuum_drake.sensing import EstimationConfig, SensorSuiteConfig
from continuum_drake.teleop import AddTeleoperation, TeleopConfig, channel_config


def _feeds(builder_diagram, system, port):
    """The name of the system whose output feeds ``system``'s input ``port``."""
    target = system.GetInputPort(port)
    for (in_system, in_index), (out_system, out_index) in builder_diagram.connection_map().items():
        if in_system is system and in_index == target.get_index():
            return out_system.get_name(), out_system.get_output_port(out_index).get_name()
    raise AssertionError(f"{system.get_name()}.{port} is not connected")


def test_estimated_sensing_closes_the_slave_loops_on_the_estimators():
    config = experiment_config(
        "unknown_obstacle", 0.1, channel=channel_config("model_mediated"), sensing="estimated"
    )
    builder = DiagramBuilder()
    loop = AddTeleoperation(builder, config)
    diagram = builder.Build()
    controller = loop.slave.slave_controller
    assert _feeds(diagram, controller, "muscle_lengths") == ("state_estimator", "tendon_lengths")
    estimator = loop.channel.environment_estimator
    assert _feeds(diagram, estimator, "contact_forces") == (
        "contact_estimator",
        "external_force",
    )
    assert _feeds(diagram, loop.channel.slave_error_inputs, "u1") == (
        "state_estimator",
        "section_bends",
    )
    # What the estimators read: the sensors (the pressures through the muscles' map).
    filter_ = loop.slave.sensing.state_estimator
    assert _feeds(diagram, filter_, "encoders") == ("encoders_sensor", "measurement")
    assert _feeds(diagram, filter_, "tau") == ("measured_actuation", "y0")
    assert {"estimated_state", "estimated_contact_forces"} <= set(loop.ports)
    # Ground truth: the plant's own signals, and no estimator.
    builder = DiagramBuilder()
    truth = AddTeleoperation(builder, replace(config, sensing="ground_truth"))
    diagram = builder.Build()
    assert truth.slave.sensing is None and "estimated_state" not in truth.ports
    assert _feeds(diagram, truth.slave.slave_controller, "muscle_lengths") == (
        "octarm",
        "tendon_lengths",
    )


def test_the_sensing_choice_loads_from_yaml_and_is_checked_by_name():
    config = load_config(TeleopConfig, data="sensing: estimated\n")
    assert config.sensing == "estimated"
    with pytest.raises(ValueError, match="sensing"):
        TeleopConfig(sensing="guessed")
    with pytest.raises(ValueError, match="sensing"):
        KmfConfig(goals=[[0.0, 0.9, -0.8]], sensing="guessed")
    suite = SensorSuiteConfig()
    with pytest.raises(ValueError, match="pressures"):
        EstimationConfig(sensors=replace(suite, pressures=replace(suite.pressures, enabled=False)))


def test_kmf_with_estimated_sensing_reads_the_estimators_tip_and_simulates_no_camera():
    config = KmfConfig(goals=line_path()[:2].tolist(), sensing="estimated")
    diagram = MakeKmfDiagram(config)
    names = {diagram.GetSystems()[k].get_name() for k in range(len(diagram.GetSystems()))}
    assert "state_estimator" in names and "camera" not in names and "camera_sensor" not in names
    assert diagram.HasOutputPort("estimated_state") and diagram.HasOutputPort("true_tip_position")
    kmf = diagram.GetSubsystemByName("kmf")
    assert _feeds(diagram, kmf, "tip_position") == ("estimated_tip_in_camera", "y0")


def test_configurations_refuse_what_the_sensing_cannot_serve_by_name():
    from continuum_drake.analysis.direct import linearize_teleoperation
    from continuum_drake.experiments.distributed import DistributedConfig
    from continuum_drake.experiments.hardware import HardwareTeleopConfig
    from continuum_drake.params import OCTARM
    from continuum_drake.pcc import PccModel
    from continuum_drake.sensing import PccKalmanFilter

    with pytest.raises(ValueError, match="sensing must be 'estimated'"):
        HardwareTeleopConfig(haptoct="/dev/a", octarm="/dev/b", channel="model_mediated")
    with pytest.raises(ValueError, match="sensing must be 'estimated'"):
        DistributedConfig(octarm="/dev/b", channel="model_mediated")
    HardwareTeleopConfig(
        haptoct="/dev/a", octarm="/dev/b", channel="model_mediated", sensing="estimated"
    )
    with pytest.raises(ValueError, match="sensing must be 'ground_truth'"):
        linearize_teleoperation(
            replace(experiment_config("unknown_obstacle", 0.1), sensing="estimated")
        )
    suite = SensorSuiteConfig()
    with pytest.raises(ValueError, match="sensors.gyros.rate"):
        PccKalmanFilter(PccModel(OCTARM), replace(suite, gyros=replace(suite.gyros, rate=500.0)))
