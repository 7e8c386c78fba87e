"""``continuum_drake.simulation``: ``run_diagram``'s paced runs use one BLAS thread."""

import pytest
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from threadpoolctl import threadpool_info

from continuum_drake.simulation import one_blas_thread, run_diagram


def blas_threads():
    return max(info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas")


class BlasThreadProbe(LeafSystem):
    """Records numpy's BLAS thread count at each of its publish events."""

    def __init__(self):
        LeafSystem.__init__(self)
        self.seen = []
        self.DeclarePeriodicPublishEvent(
            0.01, 0.0, lambda context: self.seen.append(blas_threads())
        )


def run_probe(rate):
    builder = DiagramBuilder()
    probe = builder.AddSystem(BlasThreadProbe())
    run_diagram(builder.Build(), 0.05, SimulatorConfig(target_realtime_rate=rate))
    return probe.seen


def test_paced_runs_use_one_blas_thread_and_restore_the_count():
    before = blas_threads()
    if before == 1:
        pytest.skip("numpy's BLAS already runs one thread here (OPENBLAS_NUM_THREADS=1?)")
    with one_blas_thread():
        assert blas_threads() == 1
    assert blas_threads() == before
    assert set(run_probe(1.0)) == {1}
    assert set(run_probe(0.0)) == {before}
    assert blas_threads() == before


def test_dense_output_follows_the_closed_form_without_forcing_steps():
    # x'' + 2 zeta w x' + w^2 x = 0 from x = 1: the spline through the steps against the exact
    # solution; a 10 ms periodic logger instead ends a step every 10 ms.
    import numpy as np
    from pydrake.systems.primitives import LinearSystem, LogVectorOutput

    w, zeta = 2 * np.pi, 0.1
    config = SimulatorConfig(integration_scheme="radau3", accuracy=1e-4, max_step_size=0.05)

    def run(logged):
        builder = DiagramBuilder()
        oscillator = builder.AddSystem(
            LinearSystem(
                np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]]),
                np.zeros((2, 0)),
                np.eye(2),
                np.zeros((2, 0)),
            )
        )
        if logged:
            LogVectorOutput(oscillator.get_output_port(), builder, 0.01)

        def start(diagram, context):
            oscillator.GetMyMutableContextFromRoot(context).SetContinuousState([1.0, 0.0])

        return run_diagram(builder.Build(), 4.0, config, set_initial=start, dense_output=not logged)

    dense, logged = run(False), run(True)
    times = np.linspace(0.0, 4.0, 401)
    wd = w * np.sqrt(1 - zeta**2)
    exact = np.exp(-zeta * w * times) * (np.cos(wd * times) + zeta * w / wd * np.sin(wd * times))
    assert dense.dense_output(times).shape == (401, 2) and logged.dense_output is None
    assert np.abs(dense.dense_output(times)[:, 0] - exact).max() < 1e-3
    steps = [r.simulator.get_integrator().get_num_steps_taken() for r in (dense, logged)]
    assert steps[1] >= 400 and steps[0] < 0.8 * steps[1]


def test_the_step_experiments_sample_the_dense_output_every_log_period():
    import numpy as np

    from continuum_drake.experiments.pcc_steps import LOG_PERIOD, TABLE_3_2, run_experiment

    model, times, states, stats = run_experiment(TABLE_3_2[3], duration=2.0)
    assert np.allclose(np.diff(times), LOG_PERIOD) and times[-1] == pytest.approx(2.0)
    assert states.shape == (len(times), 2 * model.nq) and np.all(np.isfinite(states))
    assert stats["steps"] < 0.5 * len(times)  # the samples do not end integrator steps


def test_a_given_context_runs_on_from_its_own_time():
    # Drake's ApplySimulatorConfig sets the context's time to 0; run_diagram keeps it.
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    builder = DiagramBuilder()
    integrator = builder.AddSystem(Integrator(1))
    builder.Connect(
        builder.AddSystem(ConstantVectorSource([1.0])).get_output_port(),
        integrator.get_input_port(),
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    context.SetTime(5.0)
    context.SetContinuousState([3.0])
    run = run_diagram(diagram, 5.5, SimulatorConfig(), context=context)
    assert run.simulator.get_context().get_time() == pytest.approx(5.5)
    assert run.simulator.get_context().get_continuous_state_vector().GetAtIndex(0) == pytest.approx(
        3.5
    )


@pytest.mark.parametrize(
    "field, value",
    [
        ("max_step_size", 1e-300),
        ("max_step_size", 0.0),
        ("accuracy", 1e-300),
        ("target_realtime_rate", 1e-300),
        ("target_realtime_rate", float("inf")),
        ("integration_scheme", "leapfrog"),
    ],
)
def test_tiny_or_huge_settings_are_refused_by_name_not_run_for_ever(field, value):
    """Finite but absurd settings (a 1e-300 s step, a 1e-300 real-time rate) would hang a run:
    refused before it starts, naming the field."""
    from pydrake.systems.analysis import SimulatorConfig

    from continuum_drake.params import OCTARM_CH3
    from continuum_drake.pcc import MakePccDiagram, PccModel, StepTorques
    from continuum_drake.simulation import run_diagram

    model = PccModel(OCTARM_CH3)
    config = SimulatorConfig()
    setattr(config, field, value)
    with pytest.raises(ValueError, match=f"simulator_config.{field}"):
        run_diagram(
            MakePccDiagram(model, StepTorques([0.0] * model.nq, step_time=0.0)), 1.0, config
        )
    with pytest.raises(ValueError, match="interval"):
        run_diagram(MakePccDiagram(model, StepTorques([0.0] * model.nq)), 1.0, interval=1e-300)
