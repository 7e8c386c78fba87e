"""The loop diagrams convert to AutoDiffXd and clone (issue: every system in the loop diagrams
converts), and the converted diagram computes the same values as the float one."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator, Simulator_

from continuum_drake._scalar import values
from continuum_drake.experiments.kmf_tracking import line_path
from continuum_drake.experiments.pcc_steps import TABLE_3_2, experiment_model, experiment_torques
from continuum_drake.experiments.teleoperation import experiment_config
from continuum_drake.kmf.loop import KmfConfig, MakeKmfDiagram
from continuum_drake.pcc import MakePccDiagram
from continuum_drake.teleop import MakeTeleoperation


def pcc_diagram(plant="pcc"):
    model = experiment_model(TABLE_3_2[3])
    return MakePccDiagram(
        model, experiment_torques(model, TABLE_3_2[3], step_time=0.0), plant=plant
    )


DIAGRAMS = {
    "experiment 3, direct channel": (
        lambda: MakeTeleoperation(experiment_config("unknown_obstacle", 0.1)),
        "slave_state",
        0.05,
    ),
    "experiment 3, wave channel": (
        lambda: MakeTeleoperation(experiment_config("unknown_obstacle", 0.1, channel="wave")),
        "cable_forces",
        0.05,
    ),
    "KMF, ideal camera": (
        lambda: MakeKmfDiagram(KmfConfig(goals=line_path()[:3].tolist(), camera="ideal")),
        "state",
        1.2,
    ),
    "PCC experiment": (pcc_diagram, "state", 0.05),
    "PCC experiment, MultibodyPlant": (lambda: pcc_diagram("multibody"), "state", 0.05),
}


@pytest.mark.parametrize("name", list(DIAGRAMS))
def test_diagram_converts_clones_and_computes_the_same_values(name):
    make, port, seconds = DIAGRAMS[name]
    diagram = make()
    converted = diagram.ToAutoDiffXd()
    clone = diagram.Clone()
    results = []
    for system, simulator_type in (
        (diagram, Simulator),
        (clone, Simulator),
        (converted, Simulator_[AutoDiffXd]),
    ):
        simulator = simulator_type(system)
        if name.startswith("KMF"):
            regulators = system.GetSubsystemByName("regulators")
            regulators.set_initial_output_value(
                regulators.GetMyMutableContextFromRoot(simulator.get_mutable_context()),
                np.full(9, 0.275e6),
            )
        simulator.AdvanceTo(seconds)
        results.append(values(system.GetOutputPort(port).Eval(simulator.get_context())))
    np.testing.assert_array_equal(results[0], results[1])
    np.testing.assert_allclose(results[2], results[0], rtol=1e-9, atol=1e-12)
    assert np.all(np.isfinite(results[0])) and np.abs(results[0]).max() > 0


def test_haptoct_device_has_a_symbolic_form():
    from pydrake.symbolic import Variable

    from continuum_drake.haptoct import HaptOctDevice, Operator
    from continuum_drake.teleop import HoldIntent

    device = HaptOctDevice(quantize_encoder=False)
    symbolic_device = device.ToSymbolic()
    n = 3 * device.N
    q = np.array([Variable(f"q{k}") for k in range(n)])
    f = np.array([Variable(f"f{k}") for k in range(n)])
    context = symbolic_device.CreateDefaultContext()
    symbolic_device.set_state(context, q, np.zeros(n))
    symbolic_device.GetInputPort("operator_force").FixValue(context, f)
    symbolic_device.GetInputPort("cable_forces").FixValue(context, np.zeros(n))
    updated = (
        symbolic_device.EvalUniquePeriodicDiscreteUpdate(context)
        .get_vector(symbolic_device.configuration_state)
        .CopyToVector()
    )
    rng = np.random.default_rng(0)
    q0, f0 = np.tile([0.3, -0.2, 0.15], 3) + rng.normal(0, 0.01, n), rng.normal(0, 0.5, n)
    numeric = device.CreateDefaultContext()
    device.set_configuration(numeric, q0)
    device.GetInputPort("operator_force").FixValue(numeric, f0)
    device.GetInputPort("cable_forces").FixValue(numeric, np.zeros(n))
    expected = (
        device.EvalUniquePeriodicDiscreteUpdate(numeric)
        .get_vector(device.configuration_state)
        .CopyToVector()
    )
    environment = {**dict(zip(q, q0)), **dict(zip(f, f0))}
    np.testing.assert_allclose([e.Evaluate(environment) for e in updated], expected, rtol=1e-12)
    with pytest.raises(ValueError, match="quantize_encoder=False"):
        HaptOctDevice().ToSymbolic()
    # The operator's intent is a numeric function of time: no symbolic form (Drake's diagram
    # builder would evaluate it at a symbolic time to find feedthrough), a clear refusal instead.
    with pytest.raises(RuntimeError, match="scalar conversion"):
        Operator(HoldIntent(), 3).ToSymbolic()
