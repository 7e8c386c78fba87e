"""A synthetic identification log for the tests: a ``PccModel`` driven by three sines per
coordinate, simulated by Drake (radau3)."""

import numpy as np


def multisine_log(model, duration=4.0, period=1e-3, seed=0, torque_scale=1.0, accuracy=1e-4):
    """(times, q, commanded tau) of ``model`` under three sines per coordinate (axial ones 20x
    larger [N]); the torque that acts is ``torque_scale`` times the commanded one."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, Gain, LogVectorOutput, Sine

    from continuum_drake.pcc import PccPlant

    rng = np.random.default_rng(seed)
    builder = DiagramBuilder()
    plant = builder.AddSystem(PccPlant(model))
    adder = builder.AddSystem(Adder(3, model.nq))
    scale = np.where(np.isin(np.arange(model.nq), model.s_index), 20.0, 1.0)  # axial forces [N]
    for k in range(3):
        sine = builder.AddSystem(
            Sine(
                rng.uniform(0.2, 1.0, model.nq) * scale,
                2 * np.pi * rng.uniform(0.2, 3.0, model.nq),
                rng.uniform(0, 6.3, model.nq),
            )
        )
        builder.Connect(sine.get_output_port(0), adder.get_input_port(k))
    gain = builder.AddSystem(Gain(torque_scale, model.nq))
    builder.Connect(adder.get_output_port(), gain.get_input_port())
    builder.Connect(gain.get_output_port(), plant.GetInputPort("tau"))
    q_log = LogVectorOutput(plant.GetOutputPort("q"), builder, period)
    tau_log = LogVectorOutput(adder.get_output_port(), builder, period)
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="radau3", accuracy=accuracy, max_step_size=1e-2),
        simulator,
    )
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    q = q_log.FindLog(context)
    return q.sample_times(), q.data().T, tau_log.FindLog(context).data().T
