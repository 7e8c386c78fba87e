"""The layers (library <- experiments <- scripts and tools), the builders' handles and exported
ports, YAML configurations, and diagrams that run the same in a second Simulator or a Clone."""

import ast
import dataclasses
import os
import sys

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import System

from continuum_drake.config_io import load_config, save_config
from continuum_drake.experiments.teleoperation import experiment_config
from continuum_drake.teleop import (
    AddDirectChannel,
    AddHaptOctMaster,
    AddOctArmSlave,
    AddTeleoperation,
    AddWaveChannel,
    MakeTeleoperation,
    SweepIntent,
    TeleopConfig,
)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = os.path.join(ROOT, "continuum_drake")
TOOLING = {"bench.py", "report.py", "components.py", "cli.py"}
DEPRECATED_ALIASES = {"pcc_experiments.py", "kmf_experiments.py", os.path.join("teleop", "__init__.py"), "search.py"}
"""Library modules that keep an old public name importable from where the README showed it,
by forwarding to the experiments layer (with a DeprecationWarning)."""
FORBIDDEN = ("continuum_drake.experiments", "diagrams", "continuum_drake.bench", "continuum_drake.report", "continuum_drake.cli",
             "continuum_drake.components", "argparse")


def library_modules():
    for directory, _, files in os.walk(PACKAGE):
        relative = os.path.relpath(directory, PACKAGE)
        if relative.split(os.sep)[0] in ("experiments", "__pycache__"):
            continue
        for name in files:
            path = os.path.normpath(os.path.join(relative, name))
            if name.endswith(".py") and path not in TOOLING:
                yield path


def imported_names(source):
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module


def test_the_library_imports_no_experiments_scripts_or_tooling_and_parses_no_arguments():
    checked = 0
    for path in library_modules():
        source = open(os.path.join(PACKAGE, path)).read()
        checked += 1
        for name in imported_names(source):
            if path in DEPRECATED_ALIASES and name.startswith("continuum_drake.experiments"):
                continue
            assert not any(name == f or name.startswith(f + ".") for f in FORBIDDEN), f"{path} imports {name}"
        if path not in DEPRECATED_ALIASES:
            assert "continuum_drake.experiments" not in source, f"{path} names the experiments layer"
        assert '"out"' not in source and "'out/" not in source and '"out/' not in source, f"{path} writes under out/"
    assert checked > 20


def test_experiments_import_no_scripts_or_tooling():
    for name in os.listdir(os.path.join(PACKAGE, "experiments")):
        if name.endswith(".py"):
            source = open(os.path.join(PACKAGE, "experiments", name)).read()
            for imported in imported_names(source):
                assert not imported.startswith(("diagrams", "continuum_drake.bench", "continuum_drake.report",
                                                "continuum_drake.components")), f"experiments/{name}: {imported}"


def check_handles(handles):
    """Every handle that is a System is the system named like the field."""
    systems = 0
    for field in dataclasses.fields(handles):
        value = getattr(handles, field.name)
        if isinstance(value, System):
            assert value.get_name() == field.name
            systems += 1
    assert systems >= 3


@pytest.mark.parametrize("channel", ["direct", "wave"])
def test_builders_return_handles_named_like_their_systems(channel):
    from pydrake.systems.framework import DiagramBuilder

    config = experiment_config("unknown_obstacle", 0.1, channel=channel)
    builder = DiagramBuilder()
    master, slave = AddHaptOctMaster(builder, config), AddOctArmSlave(builder, config)
    channel_handles = (AddDirectChannel if channel == "direct" else AddWaveChannel)(builder, master, slave, config)
    for handles in (master, slave, channel_handles):
        check_handles(handles)
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(handles, dataclasses.fields(handles)[0].name, None)
    builder.Build()  # every input connected


@pytest.mark.parametrize("channel", ["direct", "wave"])
def test_make_teleoperation_exports_named_ports(channel):
    diagram = MakeTeleoperation(experiment_config("unknown_obstacle", 0.1, channel=channel))
    names = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert {"cable_forces", "master_configuration", "slave_state", "contact_force", "hand_force", "pressures"} <= names
    assert ("observed_energy" in names) == (channel == "wave")
    assert diagram.get_name() == "teleoperation" and diagram.num_input_ports() == 0
    assert diagram.GetOutputPort("slave_state").size() == 2 * diagram.GetSubsystemByName("octarm").model.nq


def test_make_teleoperation_without_slave_has_no_slave_ports():
    diagram = MakeTeleoperation(experiment_config("max_length"))
    assert not diagram.HasOutputPort("slave_state") and diagram.HasOutputPort("cable_forces")


@pytest.mark.parametrize("experiment", ["max_length", "known_obstacle", "unknown_obstacle"])
def test_teleop_config_round_trips_through_yaml(experiment):
    config = experiment_config(experiment, 0.1, channel="wave" if experiment == "unknown_obstacle" else "direct")
    text = save_config(config)
    loaded = load_config(TeleopConfig, data=text)
    assert save_config(loaded) == text
    for t in (0.0, 3.3, 9.7):
        np.testing.assert_array_equal(loaded.intent(t)[0], config.intent(t)[0])
    assert type(loaded.intent) is type(config.intent)


def test_yaml_overrides_keep_defaults_and_bad_values_name_the_field():
    config = load_config(TeleopConfig, data="duration: 3.0\nintent: !SweepIntent {theta: 0.4}\n"
                                             "impedance: {C_e: 300.0}\n")
    assert config.duration == 3.0 and config.impedance.C_e == 300.0 and config.impedance.C_de == 10.0
    assert isinstance(config.intent, SweepIntent) and config.intent.theta == 0.4
    with pytest.raises(ValueError, match="C_e"):
        load_config(TeleopConfig, data="impedance: {C_e: -1.0}\n")
    with pytest.raises(ValueError, match="rate"):
        load_config(TeleopConfig, data="master_to_slave: {rate: 0.0}\n")
    with pytest.raises(ValueError, match="channel"):
        load_config(TeleopConfig, data="channel: pigeon\n")
    with pytest.raises(ValueError, match="TeleopConfig"):
        load_config(TeleopConfig, data="no_such_field: 1\n")


def run_for(diagram, context, seconds):
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(seconds)
    return diagram.GetOutputPort("slave_state").Eval(simulator.get_context()).copy()


@pytest.mark.parametrize("channel", ["direct", "wave"])
def test_a_second_simulator_and_a_clone_give_the_same_result(channel):
    diagram = MakeTeleoperation(experiment_config("unknown_obstacle", 0.1, duration=3.0, channel=channel))
    first = run_for(diagram, diagram.CreateDefaultContext(), 2.5)
    again = run_for(diagram, diagram.CreateDefaultContext(), 2.5)
    clone = diagram.Clone()
    cloned = run_for(clone, clone.CreateDefaultContext(), 2.5)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, cloned)
    assert np.abs(first).max() > 0.01  # the slave moved: the runs compare something


def test_names_the_readme_showed_still_import_and_warn():
    import importlib

    from continuum_drake.experiments import kmf_tracking, pcc_steps, search_studies, teleoperation

    for module, name, new in (("continuum_drake.teleop", "run_teleoperation", teleoperation),
                              ("continuum_drake.teleop", "experiment_config", teleoperation),
                              ("continuum_drake.search", "planar_study", search_studies)):
        with pytest.warns(DeprecationWarning, match=name):
            assert getattr(importlib.import_module(module), name) is getattr(new, name)
    with pytest.raises(AttributeError, match="no_such_name"):
        importlib.import_module("continuum_drake.teleop").no_such_name
    for module, new, name in (("continuum_drake.pcc_experiments", pcc_steps, "TABLE_3_2"),
                              ("continuum_drake.kmf_experiments", kmf_tracking, "lemniscate_path")):
        sys.modules.pop(module, None)
        with pytest.warns(DeprecationWarning):
            shim = importlib.import_module(module)
        assert getattr(shim, name) is getattr(new, name)


def test_two_simulators_advanced_in_turns_do_not_interfere():
    diagram = MakeTeleoperation(experiment_config("unknown_obstacle", 0.1, duration=3.0))
    alone = run_for(diagram, diagram.CreateDefaultContext(), 2.5)
    first, second = Simulator(diagram), Simulator(diagram)
    for t in np.arange(0.25, 2.51, 0.25):  # the plant and the surface share nothing between contexts
        first.AdvanceTo(t)
        second.AdvanceTo(t)
    for simulator in (first, second):
        np.testing.assert_array_equal(diagram.GetOutputPort("slave_state").Eval(simulator.get_context()), alone)


def test_a_continuous_slave_without_a_step_size_is_refused_not_hung():
    from dataclasses import replace

    config = experiment_config("unknown_obstacle", 0.1)
    with pytest.raises(ValueError, match="max_step_size"):
        replace(config, slave_time_step=0.0, simulator_config=type(config.simulator_config)(max_step_size=0.0))


def test_add_teleoperation_exports_what_make_teleoperation_exports():
    from pydrake.systems.framework import DiagramBuilder

    config = experiment_config("unknown_obstacle", 0.1, channel="wave")
    loop = AddTeleoperation(DiagramBuilder(), config)
    diagram = MakeTeleoperation(config)
    assert sorted(loop.ports) == sorted(diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports()))
    assert loop.master.impedance.get_name() == "impedance" and loop.slave.octarm.get_name() == "octarm"
