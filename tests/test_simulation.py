"""``continuum_drake.simulation``: ``run_diagram``'s paced runs use one BLAS thread."""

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
        self.DeclarePeriodicPublishEvent(0.01, 0.0, lambda context: self.seen.append(blas_threads()))


def run_probe(rate):
    builder = DiagramBuilder()
    probe = builder.AddSystem(BlasThreadProbe())
    run_diagram(builder.Build(), 0.05, SimulatorConfig(target_realtime_rate=rate))
    return probe.seen


def test_paced_runs_use_one_blas_thread_and_restore_the_count():
    before = blas_threads()
    with one_blas_thread():
        assert blas_threads() == 1
    assert blas_threads() == before
    assert set(run_probe(1.0)) == {1}
    assert set(run_probe(0.0)) == {before}
    assert blas_threads() == before
