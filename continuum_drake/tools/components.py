"""The table of components and their ports in the README, generated from the real diagrams.

``component_table()`` builds the project's diagrams (teleoperation over the direct and the
wave channel, KMF with the rendered camera, the estimator, the Tendril search scene), walks
their leaf systems and lists each distinct component's input and output ports with sizes.
``python -m continuum_drake.tools.components`` prints it as Markdown; a test keeps the README's copy
current.
"""

import numpy as np
from pydrake.systems.framework import PortDataType


def _ports(system, kind):
    count = system.num_input_ports() if kind == "input" else system.num_output_ports()
    get = system.get_input_port if kind == "input" else system.get_output_port
    names = []
    for i in range(count):
        port = get(i)
        size = (
            f"[{port.size()}]"
            if port.get_data_type() == PortDataType.kVectorValued
            else " (abstract)"
        )
        names.append(f"`{port.get_name()}`{size}")
    return ", ".join(names) or "-"


def _leaves(diagram):
    from pydrake.systems.framework import Diagram

    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from _leaves(system)
        else:
            yield system


def _distributed(side, config):
    """The master or slave program's diagram (on an in-memory LCM)."""
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.framework import DiagramBuilder

    from continuum_drake.distributed import AddMasterLcmChannel, AddSlaveLcmChannel
    from continuum_drake.teleop import AddHaptOctMaster, AddOctArmSlave

    builder, lcm = DiagramBuilder(), DrakeLcm("memq://")
    if side == "master":
        AddMasterLcmChannel(builder, AddHaptOctMaster(builder, config), lcm, config, session_id=1)
    else:
        AddSlaveLcmChannel(builder, AddOctArmSlave(builder, config), lcm, config, session_id=1)
    return builder.Build()


def _hardware(side):
    """The PC between two serial devices (``hardware``), or the two emulators (``emulators``)."""
    from dataclasses import replace

    from pydrake.geometry import Meshcat
    from pydrake.systems.framework import DiagramBuilder

    from continuum_drake.browser import MeshcatTeleopView
    from continuum_drake.experiments.teleoperation import experiment_config
    from continuum_drake.hardware.drivers import HaptOctSerial, OctArmValves
    from continuum_drake.hardware.emulators import AddHaptOctEmulator, AddOctArmEmulator
    from continuum_drake.hardware.endpoint import DeviceEndpoint, PtyPort
    from continuum_drake.teleop import AddTeleoperation

    config = replace(experiment_config("unknown_obstacle", 0.1), with_slave=True)
    builder = DiagramBuilder()
    if side == "pc":
        loop = AddTeleoperation(
            builder,
            config,
            master_device=HaptOctSerial("/dev/null"),
            slave_valves=OctArmValves("/dev/null", np.full(9, 0.3)),
        )
        view = builder.AddSystem(MeshcatTeleopView(Meshcat()))
        for name, port in (
            ("master_configuration", "master_configuration"),
            ("slave_configuration", "master_command"),
            ("cable_forces", "cable_forces"),
        ):
            builder.Connect(loop.ports[port], view.GetInputPort(name))
        return builder.Build()
    port = PtyPort()
    try:
        AddHaptOctEmulator(builder, config, DeviceEndpoint(port, 1, 2500))
        AddOctArmEmulator(builder, config, DeviceEndpoint(port, 2, 500))
        return builder.Build()
    finally:
        port.close()


def _diagrams():
    from dataclasses import replace

    from continuum_drake.estimator import MinimumEnergyEstimator
    from continuum_drake.experiments.kmf_tracking import line_path
    from continuum_drake.experiments.teleoperation import experiment_config
    from continuum_drake.kmf.loop import KmfConfig, MakeKmfDiagram
    from continuum_drake.params import OCTARM
    from continuum_drake.pcc import PccModel
    from continuum_drake.teleop import MakeTeleoperation
    from continuum_drake.tendril import TendrilScene

    yield "teleoperation", MakeTeleoperation(experiment_config("unknown_obstacle", 0.1))
    yield (
        "teleoperation (wave)",
        MakeTeleoperation(experiment_config("unknown_obstacle", 0.5, channel="wave")),
    )
    yield (
        "teleoperation (model-mediated)",
        MakeTeleoperation(experiment_config("unknown_obstacle", 2.0, channel="model_mediated")),
    )
    yield (
        "teleoperation (estimated sensing)",
        MakeTeleoperation(
            experiment_config(
                "unknown_obstacle", 2.0, channel="model_mediated", sensing="estimated"
            )
        ),
    )
    for law, feedforward in (("pd", "reaction_cancelling"), ("pd", "adaptive"), ("mpc", "none")):
        config = experiment_config("unknown_obstacle", 0.1)
        gains = replace(config.slave_controller, feedforward=feedforward, law=law)
        label = feedforward.replace("_", " ") if law == "pd" else law
        yield (
            f"teleoperation ({label})",
            MakeTeleoperation(replace(config, slave_controller=gains)),
        )
    yield "master program", _distributed("master", experiment_config("unknown_obstacle", 0.1))
    yield "slave program", _distributed("slave", experiment_config("unknown_obstacle", 0.1))
    yield "hardware PC", _hardware("pc")
    yield "device emulators", _hardware("emulators")
    yield "KMF", MakeKmfDiagram(KmfConfig(goals=line_path()[:2].tolist()))
    yield "estimator", MinimumEnergyEstimator(PccModel(OCTARM, 2))
    yield "search", TendrilScene().diagram
    yield "tendril slave", _tendril_slave()
    yield "tendril slave (MPC on the tendons' estimate)", _tendril_slave("mpc")
    yield "tendril slave (adaptive)", _tendril_slave("pd", "adaptive")
    yield "contact", _contact()


def _tendril_slave(law="pd", feedforward="none"):
    """The tendon-driven Tendril slave holding a shape under a tip load."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from continuum_drake.pcc.loads import TipForce
    from continuum_drake.tendons import AddTendrilSlave, TendrilConfig

    builder = DiagramBuilder()
    robot = AddTendrilSlave(builder, TendrilConfig(law=law, feedforward=feedforward))
    command = builder.AddSystem(ConstantVectorSource([0.0] * 2 * robot.model.num_sections))
    builder.Connect(command.get_output_port(), robot.command_input())
    load = builder.AddSystem(TipForce(robot.model, (0.01, 0.0, 0.0)))
    builder.Connect(robot.plant.GetOutputPort("state"), load.GetInputPort("state"))
    builder.Connect(
        load.GetOutputPort("generalized_force"), robot.plant.GetInputPort("external_forces")
    )
    return builder.Build()


def _contact():
    """The Tendril pressed into a wall (``experiments.contact``'s scene) with ``BodyContact``."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from continuum_drake.contact import AddBodyContact
    from continuum_drake.experiments.contact import demo_scene
    from continuum_drake.pcc import PccPlant
    from continuum_drake.tendons import TendrilConfig

    model = TendrilConfig().model()
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("tendril", PccPlant(model, time_step=0.002))
    contact = AddBodyContact(builder, plant, demo_scene("wall"))
    torque = builder.AddSystem(ConstantVectorSource([0.0] * model.nq))
    builder.Connect(torque.get_output_port(), plant.GetInputPort("tau"))
    builder.Connect(
        contact.GetOutputPort("generalized_force"), plant.GetInputPort("external_forces")
    )
    return builder.Build()


SKIPPED = ("VectorLogSink",)
"""Drake's own helpers that every diagram has and that are not the project's components."""


def component_table() -> tuple[list[tuple[str, str, str, str, str]], list[str]]:
    """([(component, module, used in, input ports, output ports)], one row per distinct project
    class; and the names of the Drake systems the diagrams also use)."""
    from pydrake.systems.framework import Diagram

    rows, seen, drake_used = [], {}, set()
    for label, diagram in _diagrams():
        systems = _leaves(diagram) if isinstance(diagram, Diagram) else [diagram]
        for system in systems:
            cls = type(system)
            name = cls.__name__.split("_[")[0].split("_𝓣")[0]
            if name in SKIPPED or not cls.__module__.startswith("continuum_drake"):
                drake_used.add(name)
                continue
            if name in seen:
                if label not in rows[seen[name]][2]:
                    rows[seen[name]][2].append(label)
                continue
            module = cls.__module__.replace("continuum_drake.", "")
            seen[name] = len(rows)
            rows.append([name, module, [label], _ports(system, "input"), _ports(system, "output")])
    drake_used -= set(SKIPPED)
    return [(n, m, ", ".join(u), i, o) for n, m, u, i, o in rows], sorted(drake_used)


def markdown() -> str:
    """The README's table (port sizes for the 3-section OctArm and the 2-section Tendril)."""
    rows, drake_used = component_table()
    lines = [
        "| component | module | used in | input ports [size] | output ports [size] |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| `{n}` | {m} | {u} | {i} | {o} |" for n, m, u, i, o in rows]
    lines.append("")
    lines.append(
        "Drake systems wired alongside them: " + ", ".join(f"`{n}`" for n in drake_used) + "."
    )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    np.set_printoptions(linewidth=200)
    print(markdown(), end="")
