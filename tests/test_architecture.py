"""The layers (library <- experiments <- scripts and tools), the builders' handles and exported
ports, YAML configurations, and diagrams that run the same in a second Simulator or a Clone."""

import ast
import dataclasses
import os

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
LAYERS = {"library": 0, "experiments": 1, "tools": 2}
"""The package's layers by folder: ``continuum_drake/experiments/`` and ``continuum_drake/tools/``
(with ``diagrams/`` beside it); every other module is the library. A module imports only from
its own layer or those below it."""
FORBIDDEN_IN_LIBRARY = ("argparse",)


def layer_of(module):
    """The layer of a ``continuum_drake`` module name (dotted), or "tools" for ``diagrams``."""
    parts = module.split(".")
    if parts[0] == "diagrams":
        return "tools"
    return parts[1] if len(parts) > 1 and parts[1] in ("experiments", "tools") else "library"


def package_modules():
    """(dotted name, path) of every module of the package."""
    for directory, _, files in os.walk(PACKAGE):
        if "__pycache__" in directory:
            continue
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(directory, name)
                dotted = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
                yield dotted.removesuffix(".__init__"), path


def imported_names(source):
    """Every module an import statement names, at module level and inside functions alike
    (``from continuum_drake import x`` names ``continuum_drake.x``)."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module
            if node.module == "continuum_drake":
                yield from (f"continuum_drake.{alias.name}" for alias in node.names)


def test_no_module_imports_a_higher_layer_inside_functions_included():
    checked = 0
    for module, path in package_modules():
        source = open(path).read()
        layer = LAYERS[layer_of(module)]
        for name in imported_names(source):
            if name.startswith(("continuum_drake.", "diagrams")):
                assert LAYERS[layer_of(name)] <= layer, (
                    f"{module} imports {name}, of a higher layer"
                )
            if layer == 0:
                assert name not in FORBIDDEN_IN_LIBRARY, f"{module} imports {name}"
        if layer == 0:
            assert '"out"' not in source and "'out/" not in source and '"out/' not in source, (
                f"{module} writes under out/"
            )
        checked += 1
    assert checked > 40


def test_the_rooms_of_the_package_import_each_other_without_a_cycle():
    """The package's rooms (its subpackages and top-level modules) form an acyclic import graph,
    counting imports inside functions: no room reaches back into one that imports it."""
    import graphlib

    def room(module):
        return module.split(".")[1] if module.count(".") >= 1 else None

    graph = {}
    for module, path in package_modules():
        source = room(module)
        if source is None:
            continue
        graph.setdefault(source, set())
        for name in imported_names(open(path).read()):
            if name.startswith("continuum_drake.") and room(name) != source:
                graph[source].add(room(name))
    graphlib.TopologicalSorter(graph).prepare()  # raises CycleError naming the cycle
    assert {"pcc", "multibody", "teleop", "kmf", "analysis", "search", "tools"} <= set(graph)


def test_every_subpackage_exports_what_its_modules_define():
    """``continuum_drake.<subpackage>.X`` works for the public systems and builders."""
    import importlib

    for subpackage, names in (
        ("hardware", ["HaptOctSerial", "OctArmValves", "AddHaptOctEmulator"]),
        ("kmf", ["KmfController", "MakeKmfDiagram", "KmfConfig"]),
        ("analysis", ["delay_stability_map", "critical_drift_gain"]),
        ("search", ["SearchProblem", "actor_critic"]),
        ("pcc", ["PccPlant", "PccModel", "MakePccDiagram", "to_sdf", "JointSprings"]),
        ("network", ["NetworkLink", "WaveVariableLink", "EnvironmentEstimator"]),
        ("distributed", ["AddMasterLcmChannel", "AddSlaveLcmChannel"]),
        ("teleop", ["AddTeleoperation", "MakeTeleoperation", "TeleopConfig"]),
    ):
        module = importlib.import_module(f"continuum_drake.{subpackage}")
        for name in names:
            assert hasattr(module, name), f"continuum_drake.{subpackage}.{name}"
            assert name in module.__all__, f"continuum_drake.{subpackage}.__all__ lacks {name}"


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
    channel_handles = (AddDirectChannel if channel == "direct" else AddWaveChannel)(
        builder, master, slave, config
    )
    for handles in (master, slave, channel_handles):
        check_handles(handles)
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(handles, dataclasses.fields(handles)[0].name, None)
    builder.Build()  # every input connected


@pytest.mark.parametrize("channel", ["direct", "wave"])
def test_make_teleoperation_exports_named_ports(channel):
    diagram = MakeTeleoperation(experiment_config("unknown_obstacle", 0.1, channel=channel))
    names = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert {
        "cable_forces",
        "master_configuration",
        "slave_state",
        "contact_force",
        "hand_force",
        "pressures",
    } <= names
    assert ("observed_energy" in names) == (channel == "wave")
    assert diagram.get_name() == "teleoperation" and diagram.num_input_ports() == 0
    assert (
        diagram.GetOutputPort("slave_state").size()
        == 2 * diagram.GetSubsystemByName("octarm").model.nq
    )


def test_make_teleoperation_without_slave_has_no_slave_ports():
    diagram = MakeTeleoperation(experiment_config("max_length"))
    assert not diagram.HasOutputPort("slave_state") and diagram.HasOutputPort("cable_forces")


@pytest.mark.parametrize("experiment", ["max_length", "known_obstacle", "unknown_obstacle"])
def test_teleop_config_round_trips_through_yaml(experiment):
    config = experiment_config(
        experiment, 0.1, channel="wave" if experiment == "unknown_obstacle" else "direct"
    )
    text = save_config(config)
    loaded = load_config(TeleopConfig, data=text)
    assert save_config(loaded) == text
    for t in (0.0, 3.3, 9.7):
        np.testing.assert_array_equal(loaded.intent(t)[0], config.intent(t)[0])
    assert type(loaded.intent) is type(config.intent)


def test_yaml_overrides_keep_defaults_and_bad_values_name_the_field():
    config = load_config(
        TeleopConfig,
        data="duration: 3.0\nintent: !SweepIntent {theta: 0.4}\nimpedance: {C_e: 300.0}\n",
    )
    assert (
        config.duration == 3.0 and config.impedance.C_e == 300.0 and config.impedance.C_de == 10.0
    )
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
    diagram = MakeTeleoperation(
        experiment_config("unknown_obstacle", 0.1, duration=3.0, channel=channel)
    )
    first = run_for(diagram, diagram.CreateDefaultContext(), 2.5)
    again = run_for(diagram, diagram.CreateDefaultContext(), 2.5)
    clone = diagram.Clone()
    cloned = run_for(clone, clone.CreateDefaultContext(), 2.5)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, cloned)
    assert np.abs(first).max() > 0.01  # the slave moved: the runs compare something


def test_two_simulators_advanced_in_turns_do_not_interfere():
    diagram = MakeTeleoperation(experiment_config("unknown_obstacle", 0.1, duration=3.0))
    alone = run_for(diagram, diagram.CreateDefaultContext(), 2.5)
    first, second = Simulator(diagram), Simulator(diagram)
    for t in np.arange(
        0.25, 2.51, 0.25
    ):  # the plant and the surface share nothing between contexts
        first.AdvanceTo(t)
        second.AdvanceTo(t)
    for simulator in (first, second):
        np.testing.assert_array_equal(
            diagram.GetOutputPort("slave_state").Eval(simulator.get_context()), alone
        )


def test_a_continuous_slave_without_a_step_size_is_refused_not_hung():
    from dataclasses import replace

    config = experiment_config("unknown_obstacle", 0.1)
    with pytest.raises(ValueError, match="max_step_size"):
        replace(
            config,
            slave_time_step=0.0,
            simulator_config=type(config.simulator_config)(max_step_size=0.0),
        )


def test_add_teleoperation_exports_what_make_teleoperation_exports():
    from pydrake.systems.framework import DiagramBuilder

    config = experiment_config("unknown_obstacle", 0.1, channel="wave")
    loop = AddTeleoperation(DiagramBuilder(), config)
    diagram = MakeTeleoperation(config)
    assert sorted(loop.ports) == sorted(
        diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())
    )
    assert (
        loop.master.impedance.get_name() == "impedance" and loop.slave.octarm.get_name() == "octarm"
    )


def test_a_delay_set_in_yaml_reaches_the_slave_watchdog():
    """The link owns the watchdog: delay + jitter + margin, read from the configuration file."""
    config = load_config(
        TeleopConfig,
        data="master_to_slave: {delay: 1.0, jitter: 0.2}\n"
        "slave_controller: {watchdog_margin: 0.3}\n",
    )
    assert config.slave_watchdog_timeout() == pytest.approx(1.5)
    diagram = MakeTeleoperation(config)
    controller = diagram.GetSubsystemByName("slave_controller")
    assert controller.watchdog_timeout == pytest.approx(1.5)
    # A command one second old (the delay) is fresh, not stale: the slave does not freeze.
    context = controller.CreateDefaultContext()
    assert controller.is_fresh(1.0, np.zeros(9)) and not controller.is_fresh(1.6, np.zeros(9))
    # Over the delayed link the slave follows: the watchdog stays off once commands arrive.
    simulator = Simulator(diagram)
    simulator.AdvanceTo(3.0)
    watchdog = diagram.GetOutputPort("watchdog").Eval(simulator.get_context())[0]
    assert watchdog == 0.0 and context is not None


def test_a_watchdog_margin_the_link_cannot_meet_is_refused_by_name():
    with pytest.raises(ValueError, match="slave_controller.watchdog_margin .* packet period"):
        load_config(
            TeleopConfig,
            data="master_to_slave: {rate: 5.0}\nslave_controller: {watchdog_margin: 0.1}\n",
        )
    with pytest.raises(ValueError, match="watchdog_margin"):
        load_config(TeleopConfig, data="slave_controller: {watchdog_margin: 0.0}\n")


@pytest.mark.parametrize(
    "text, cls",
    [
        ("channel: !WaveChannelConfig {pretension: 2.5}\n", "WaveChannelConfig"),
        (
            "channel: !ModelMediatedChannelConfig {model_renderer: {drift_gain: 2.0}}\n",
            "ModelMediatedChannelConfig",
        ),
        ("duration: 3.0\n", "DirectChannelConfig"),
    ],
)
def test_channels_are_tagged_configurations_that_round_trip(text, cls):
    config = load_config(TeleopConfig, data=text)
    assert type(config.channel).__name__ == cls
    saved = save_config(config)
    assert save_config(load_config(TeleopConfig, data=saved)) == saved
    diagram = MakeTeleoperation(config)  # the configuration builds its own channel
    assert diagram.HasOutputPort("felt_slave_error")
    assert diagram.HasOutputPort("observed_energy") == (cls == "WaveChannelConfig")
    assert diagram.HasOutputPort("rendered_model") == (cls == "ModelMediatedChannelConfig")


def test_no_builder_branches_on_the_channel_name():
    """No module outside the channels compares ``channel`` with a channel's name."""
    import re

    pattern = re.compile(
        r"channel\s*(==|!=)\s*[\"'](direct|wave|model_mediated)[\"']|"
        r"[\"'](direct|wave|model_mediated)[\"']\s*(==|!=)\s*\w*channel"
    )
    for module, path in package_modules():
        if ".teleop.channels" in module:
            continue
        assert not pattern.search(open(path).read()), f"{module} branches on a channel's name"


def test_the_robot_is_chosen_by_the_configuration_and_its_model_built_once():
    from continuum_drake.pcc import PccModel

    config = load_config(
        TeleopConfig, data="robot: {segments_per_section: 3, joint_placement: midpoint}\n"
    )
    builds = []
    original = PccModel.__init__

    def counting(self, *args, **kwargs):
        builds.append(1)
        original(self, *args, **kwargs)

    PccModel.__init__ = counting
    try:
        from pydrake.systems.framework import DiagramBuilder

        loop = AddTeleoperation(DiagramBuilder(), config)
    finally:
        PccModel.__init__ = original
    assert len(builds) == 1  # by the slave's builder, kept on its handle
    model = loop.slave.model
    assert model.segments_per_section == 3 and model.joint_placement == "midpoint"
    assert loop.slave.octarm.model is model and loop.slave.slave_controller.model is model
    with pytest.raises(ValueError, match="robot.num_sections must equal"):
        load_config(TeleopConfig, data="robot: {num_sections: 2}\n")
    with pytest.raises(ValueError, match="robot.preset"):
        load_config(TeleopConfig, data="robot: {preset: snake}\n")


def test_the_tests_mirror_the_package():
    """Every folder of tests/ names a subpackage of continuum_drake (or diagrams/, the scripts)."""
    tests = os.path.join(ROOT, "tests")
    folders = [
        d
        for d in os.listdir(tests)
        if os.path.isdir(os.path.join(tests, d)) and not d.startswith((".", "_"))
    ]
    assert len(folders) >= 8
    for folder in folders:
        mirrored = (
            os.path.join(PACKAGE, folder)
            if folder != "diagrams"
            else os.path.join(ROOT, "diagrams")
        )
        assert os.path.isdir(mirrored), f"tests/{folder}/ mirrors no folder of the package"
        assert any(name.startswith("test_") for name in os.listdir(os.path.join(tests, folder)))


def public_definitions(tree):
    """(qualified name, node) of the public functions and methods of a module: module-level
    functions, the methods of public classes, and those of the ``Impl`` class of a
    ``TemplateSystem`` template."""

    def visit(node, prefix, in_function, template):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if not in_function and not child.name.startswith("_"):
                    yield prefix + child.name, child
                if any("TemplateSystem" in ast.unparse(d) for d in child.decorator_list):
                    yield from visit(child, prefix + child.name + ".", False, True)
            elif isinstance(child, ast.ClassDef) and not child.name.startswith("_"):
                if not in_function or template:
                    yield from visit(child, prefix + child.name + ".", False, False)

    yield from visit(tree, "", False, False)


def test_public_functions_and_methods_carry_type_hints():
    missing = []
    for module, path in package_modules():
        if ".lcmtypes." in module:
            continue  # generated by lcm-gen
        for name, node in public_definitions(ast.parse(open(path).read())):
            arguments = node.args.posonlyargs + node.args.args + node.args.kwonlyargs
            unannotated = [
                a.arg for a in arguments if a.annotation is None and a.arg not in ("self", "cls")
            ]
            if node.returns is None and node.name != "__init__":
                unannotated.append("return")
            if unannotated:
                missing.append(f"{module}.{name}: {unannotated}")
    assert not missing, "\n".join(missing[:40]) + f"\n({len(missing)} in all)"


def test_the_wave_channel_refuses_to_run_across_processes_by_name():
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.framework import DiagramBuilder

    from continuum_drake.distributed import AddMasterLcmChannel, AddSlaveLcmChannel

    config = experiment_config("unknown_obstacle", 0.1, channel="wave")
    lcm = DrakeLcm("memq://")
    builder = DiagramBuilder()
    with pytest.raises(ValueError, match="wave channel runs in one process"):
        AddMasterLcmChannel(builder, AddHaptOctMaster(builder, config), lcm, config, 1)
    builder = DiagramBuilder()
    with pytest.raises(ValueError, match="wave channel runs in one process"):
        AddSlaveLcmChannel(builder, AddOctArmSlave(builder, config), lcm, config, 1)


def test_the_master_programs_feedback_watchdog_follows_its_link():
    from dataclasses import replace

    from pydrake.lcm import DrakeLcm
    from pydrake.systems.framework import DiagramBuilder

    from continuum_drake.distributed import AddMasterLcmChannel
    from continuum_drake.network import LinkParams

    config = experiment_config("unknown_obstacle", 0.1)
    config = replace(config, slave_to_master=LinkParams(delay=0.7, jitter=0.1, seed=1))
    builder = DiagramBuilder()
    channel = AddMasterLcmChannel(
        builder, AddHaptOctMaster(builder, config), DrakeLcm("memq://"), config, 1
    )
    assert channel.feedback_watchdog.timeout == pytest.approx(0.7 + 0.1 + 0.5)
    with pytest.raises(ValueError, match="slave_controller.watchdog_margin"):
        replace(
            config, slave_to_master=LinkParams(rate=1.0)
        )  # a margin of 0.5 s < 1 s between packets
