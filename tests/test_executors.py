"""One executor interface: in-process, local worker processes and a real Dask LocalCluster give
the same delay-stability map, report progress, and keep the other cases when one fails."""

import math

import numpy as np
import pytest

from continuum_drake.analysis import SweepError, analysis_config, delay_stability_map
from continuum_drake.executors import (
    CaseFailure,
    DaskExecutor,
    InProcessExecutor,
    ProcessExecutor,
    failures,
    make_executor,
)

DELAYS, GAINS = [0.0, 0.1], [300.0, 900.0]


def config_for(delay, gain):
    return analysis_config(delay, C_e=gain)


@pytest.fixture(scope="module")
def reference():
    return delay_stability_map(config_for, DELAYS, GAINS)


def test_a_failed_case_is_reported_with_its_case_and_the_others_kept():
    results = InProcessExecutor().map(math.sqrt, [4.0, -1.0, 9.0])
    assert results[0] == 2.0 and results[2] == 3.0
    (failure,) = failures(results)
    assert isinstance(failure, CaseFailure) and failure.index == 1 and failure.case == -1.0
    assert "ValueError: math domain error" in failure.error and "Traceback" in failure.traceback


def test_make_executor_names_what_it_accepts():
    assert isinstance(make_executor("in-process"), InProcessExecutor)
    assert make_executor("processes:3").workers == 3
    with pytest.raises(ValueError, match="executor must be"):
        make_executor("threads")
    with pytest.raises(ValueError, match="processes:N"):
        make_executor("processes:0")


@pytest.mark.slow
def test_local_processes_give_the_same_map_and_progress(reference):
    seen = []
    with ProcessExecutor(2) as workers:
        rho, sigma = delay_stability_map(
            config_for,
            DELAYS,
            GAINS,
            executor=workers,
            progress=lambda done, total: seen.append((done, total)),
        )
        results = workers.map(math.sqrt, [4.0, -1.0])  # the same workers, a second map
    np.testing.assert_array_equal(rho, reference[0])
    np.testing.assert_array_equal(sigma, reference[1])
    assert seen == [(k, 4) for k in range(1, 5)]
    assert results[0] == 2.0 and isinstance(results[1], CaseFailure)


@pytest.mark.slow
def test_a_dask_local_cluster_gives_the_same_map(reference):
    from distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        executor = DaskExecutor(client=client)
        rho, sigma = delay_stability_map(config_for, DELAYS, GAINS, executor=executor)
        np.testing.assert_array_equal(rho, reference[0])
        np.testing.assert_array_equal(sigma, reference[1])
        # A case that fails on a worker: the others' results come back with the error.
        results = executor.map(math.sqrt, [4.0, -1.0, 9.0])
        assert results[0] == 2.0 and results[2] == 3.0 and isinstance(results[1], CaseFailure)


def test_failed_sweep_points_raise_with_the_partial_map(monkeypatch):
    import continuum_drake.analysis.direct as analysis

    real = analysis.linearize_teleoperation

    def linearize(config):
        if config.impedance.C_e > 500:
            raise ValueError("this point fails")
        return real(config)

    monkeypatch.setattr(analysis, "linearize_teleoperation", linearize)
    with pytest.raises(SweepError) as info:
        delay_stability_map(config_for, [0.0], GAINS)
    rho, _ = info.value.results
    assert np.isfinite(rho[0, 0]) and np.isnan(rho[0, 1])
    assert info.value.failures[0].case[0] == (0.0, 900.0) and "this point fails" in str(info.value)


def test_the_delay_stability_script_rejects_an_unknown_executor(tmp_path, capsys):
    from scripts import load_script

    with pytest.raises(SystemExit):
        load_script("delay_stability").main(
            ["--quick", "--executor", "threads", "--out", str(tmp_path)]
        )
    assert "--executor" in capsys.readouterr().err


@pytest.mark.slow
def test_kmf_seed_runs_are_identical_on_local_processes():
    from dataclasses import replace

    from continuum_drake.experiments.kmf_tracking import KmfStudy, run_kmf_study

    study = replace(KmfStudy.quick_study(), goals_per_path=2, seeds=2)
    serial_rows, _, serial_failed = run_kmf_study(study)
    with ProcessExecutor(2) as workers:
        rows, runs, failed = run_kmf_study(study, workers)
    assert not serial_failed and not failed and len(rows) == len(runs) == 2
    timing = {"real_time_factor"}
    assert [{k: v for k, v in r.items() if k not in timing} for r in rows] == [
        {k: v for k, v in r.items() if k not in timing} for r in serial_rows
    ]


@pytest.mark.slow
def test_the_search_studies_are_identical_on_local_processes():
    """The 17 cases of ``run_search_study`` (quick sizes) on two workers, each building its own
    ``SearchProblem``: the same numbers as in process, bit for bit."""
    import json
    from dataclasses import replace

    from continuum_drake.experiments.search_studies import (
        SearchStudy,
        run_search_study,
        search_cases,
    )

    study = replace(
        SearchStudy.quick_study(),
        planar_iterations=300,
        spatial_iterations=200,
        rate_iterations=100,
        centring_steps=50,
    )
    assert len(search_cases(study)) == 17
    serial = run_search_study(study)
    messages = []
    with ProcessExecutor(2) as workers:
        parallel = run_search_study(study, progress=messages.append, executor=workers)

    def numbers(run):
        return json.dumps({k: v for k, v in run.results.items() if "wall" not in k}, sort_keys=True)

    assert numbers(parallel) == numbers(serial)
    assert np.array_equal(parallel.spatial.theta_history, serial.spatial.theta_history)
    assert all(np.array_equal(parallel.rates[k], serial.rates[k]) for k in serial.rates)
    assert "[17/17] cases done" in messages
