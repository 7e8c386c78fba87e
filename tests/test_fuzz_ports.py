"""Every input port of every project system in the loop diagrams, fed NaN, inf, huge and
negative values: a clear ``ValueError`` naming the port (or the system), or finite outputs;
never a ``SystemExit`` (Drake's assertions) or NaN on an output."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, PortDataType

from continuum_drake.estimator import MinimumEnergyEstimator
from continuum_drake.experiments.kmf_tracking import line_path
from continuum_drake.experiments.pcc_steps import TABLE_3_2, experiment_model, experiment_torques
from continuum_drake.experiments.teleoperation import experiment_config
from continuum_drake.kmf.loop import KmfConfig, MakeKmfDiagram
from continuum_drake.pcc import MakePccDiagram
from continuum_drake.teleop import MakeTeleoperation
from continuum_drake.tools.components import _tendril_slave


def leaves(diagram):
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from leaves(system)
        elif type(system).__module__.startswith("continuum_drake"):
            yield system


def with_feedforward(config, feedforward, law="pd"):
    gains = replace(config.slave_controller, feedforward=feedforward, law=law)
    return replace(config, slave_controller=gains)


def _tendril_with(feedforward):
    from pydrake.systems.framework import DiagramBuilder

    from continuum_drake.tendons import AddTendrilSlave, TendrilConfig

    builder = DiagramBuilder()
    robot = AddTendrilSlave(builder, TendrilConfig(feedforward=feedforward))
    builder.ExportInput(robot.command_input(), "command")
    return builder.Build()


def project_systems():
    model = experiment_model(TABLE_3_2[3])
    diagrams = [
        MakeTeleoperation(experiment_config("unknown_obstacle", 0.1)),
        MakeTeleoperation(experiment_config("unknown_obstacle", 0.1, channel="wave")),
        MakeTeleoperation(with_feedforward(experiment_config("unknown_obstacle", 0.1), "adaptive")),
        MakeTeleoperation(
            with_feedforward(experiment_config("unknown_obstacle", 0.1), "reaction_cancelling")
        ),
        MakeTeleoperation(
            with_feedforward(experiment_config("unknown_obstacle", 0.1), "none", "mpc")
        ),
        MakeKmfDiagram(KmfConfig(goals=line_path()[:3].tolist(), camera="ideal")),
        MakePccDiagram(model, experiment_torques(model, TABLE_3_2[3])),
        MakePccDiagram(model, experiment_torques(model, TABLE_3_2[3]), plant="multibody"),
        _tendril_slave(),  # TendonActuation, TendonController, TipForce
        _tendril_with("adaptive"),  # TendonStateEstimator, AdaptiveFeedforward on tensions
    ]
    seen = {}
    for diagram in diagrams:
        for system in leaves(diagram):
            seen.setdefault(type(system).__name__, system)
    estimator = MinimumEnergyEstimator(model)
    seen[type(estimator).__name__] = estimator
    return seen


SYSTEMS = project_systems()
BAD = {"nan": np.nan, "inf": np.inf, "-inf": -np.inf, "huge": 1e300, "negative": -1e6}


def vector_inputs(system):
    return [
        system.get_input_port(i)
        for i in range(system.num_input_ports())
        if system.get_input_port(i).get_data_type() == PortDataType.kVectorValued
    ]


def nominal_value(system, port):
    """A plausible value of the port (the default state's outputs are not available standalone)."""
    name = port.get_name()
    size = port.size()
    if name in ("state",) and hasattr(system, "model"):
        return np.concatenate([system.model.rest_q, np.zeros(system.model.nq)])
    if name == "section_bends" and hasattr(system, "model"):
        return system.model.section_bends(system.model.rest_q).reshape(-1)
    if name in ("muscle_lengths",) and hasattr(system, "model"):
        return system.model.tendon_lengths(system.model.rest_q)
    if name in ("cable_lengths", "master_position", "slave_position"):
        return np.full(size, 0.1)
    if name == "device_configuration":
        return np.tile([0.0, 0.0, 0.1], size // 3)
    if name == "command" and hasattr(system, "model") and size == 3 * system.model.num_sections:
        return np.concatenate([[0.0, 0.0, s.length] for s in system.model.sections])
    return np.zeros(size)


def run(system, bad_port, value):
    """Fix every vector input (``bad_port`` to ``value``), simulate 20 ms standalone and evaluate
    every output. Returns the outputs; raises what the system raises."""
    context = system.CreateDefaultContext()
    for port in vector_inputs(system):
        x = nominal_value(system, port)
        if port.get_name() == bad_port:
            x = np.array(x, dtype=float)
            x[len(x) // 2] = value
            x[0] = value  # a state's q as well as its qd
        port.FixValue(context, x)
    Simulator(system, context).AdvanceTo(0.02)
    outputs = []
    for i in range(system.num_output_ports()):
        port = system.get_output_port(i)
        if port.get_data_type() == PortDataType.kVectorValued:
            outputs.append(np.array(port.Eval(context), dtype=float))
    return outputs


CASES = [
    (name, port.get_name(), bad)
    for name, system in SYSTEMS.items()
    for port in vector_inputs(system)
    for bad in BAD
]


@pytest.mark.parametrize("name,port,bad", CASES, ids=[f"{n}.{p}={b}" for n, p, b in CASES])
def test_bad_input_gives_a_named_error_or_finite_outputs(name, port, bad):
    system = SYSTEMS[name]
    try:
        outputs = run(system, port, BAD[bad])
    except SystemExit as exit_:  # pragma: no cover - the failure this suite exists to catch
        pytest.fail(f"{name}: input '{port}' = {bad} ended in SystemExit: {exit_}")
    except ValueError as error:
        message = str(error)
        assert port in message or type(system).__name__.split("_")[0] in message, message
        return
    for output in outputs:
        # NaN is documented only where a system reports "no measurement" (the cameras' out-of-view).
        assert np.all(np.isfinite(output)) or name.startswith(("IdealCamera", "MarkerTracker")), (
            name,
            port,
            bad,
        )


def test_every_project_system_of_the_loop_diagrams_is_fuzzed():
    names = {n.split("_")[0] for n in SYSTEMS}
    assert {
        "HaptOctDevice",
        "Operator",
        "HaptOctImpedance",
        "MasterKinematics",
        "NetworkLink",
        "SlaveController",
        "ReactionCancelling",
        "AdaptiveFeedforward",
        "PredictiveController",
        "PccPlant",
        "PlanarSurface",
        "WaveMaster",
        "WaveSlave",
        "KmfController",
        "PrimitiveIntegrator",
        "IdealCamera",
        "StepTorques",
        "JointSprings",
        "TendonActuation",
        "TendonController",
        "TendonStateEstimator",
        "TipForce",
        "MinimumEnergyEstimator",
    } <= names
