"""One interface for running independent cases (sweep points, seeds, studies): in this process,
on local worker processes, or on a Dask distributed cluster.

``executor.map(function, cases, progress)`` returns one entry per case, in the cases' order:
the function's result, or a ``CaseFailure`` holding the case, the error and its traceback (the
other cases' results are kept). ``progress(done, total)`` is called as cases finish. Workers
build their own diagrams (Drake diagrams do not pickle): ``function`` must be importable by
name (a module-level function) and the cases picklable (the project's configurations are:
``config_io`` registers a pickle reducer for Drake's ``SimulatorConfig``). Every case runs with
one BLAS thread, so deterministic (seeded) functions give bit-identical results whatever the
executor.
"""

import concurrent.futures
import multiprocessing
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Optional, TypeVar, Union

from continuum_drake import config_io  # noqa: F401 (registers SimulatorConfig's pickle reducer)
from continuum_drake.validation import require_int, require_str

_Case = TypeVar("_Case")
_Result = TypeVar("_Result")
Progress = Callable[[int, int], None]
"""``progress(done, total)``: called as cases finish."""


@dataclass
class CaseFailure:
    """A case whose function raised: its ``index`` among the cases, the ``case`` itself, the
    ``error`` ("ValueError: ...") and the worker's ``traceback`` text."""

    index: int
    case: object
    error: str
    traceback: str


def _run_case(function, case):
    """(True, result) or (False, (error text, traceback text)); runs on the worker with one BLAS
    thread (a multithreaded BLAS sums in an order that depends on its thread count, which would
    make results differ in the last bits between executors)."""
    from continuum_drake.simulation import one_blas_thread

    try:
        with one_blas_thread():
            return True, function(case)
    except KeyboardInterrupt:
        raise
    except (
        BaseException
    ) as error:  # reported with the case (SystemExit too: Drake's assertions); the others go on
        return False, (f"{type(error).__name__}: {error}", traceback.format_exc())


def _gather(completed, index_of, count, progress):
    """The ``_run_case`` outcomes of ``count`` futures, in case order, as ``completed`` yields
    them (``index_of(future)``: its case's index); ``progress(done, count)`` after each."""
    outcomes = [None] * count
    for done, future in enumerate(completed, 1):
        try:
            outcomes[index_of(future)] = future.result()
        except Exception as error:  # the worker died or the case did not pickle
            outcomes[index_of(future)] = (False, (f"{type(error).__name__}: {error}", ""))
        if progress is not None:
            progress(done, count)
    return outcomes


def _collect(outcomes, cases):
    return [
        value if ok else CaseFailure(i, cases[i], *value) for i, (ok, value) in enumerate(outcomes)
    ]


class InProcessExecutor:
    """Runs the cases one after another in this process."""

    name = "in-process"

    def close(self) -> None:
        """Nothing to stop (every executor has ``close``)."""

    def map(
        self,
        function: Callable[[_Case], _Result],
        cases: Iterable[_Case],
        progress: Optional[Progress] = None,
    ) -> list[Union[_Result, CaseFailure]]:
        """``function(case)`` of each case, in order, or its ``CaseFailure``."""
        cases = list(cases)
        outcomes = []
        for k, case in enumerate(cases):
            outcomes.append(_run_case(function, case))
            if progress is not None:
                progress(k + 1, len(cases))
        return _collect(outcomes, cases)


class ProcessExecutor:
    """Runs the cases on ``workers`` local processes (spawned: a clean interpreter each). The
    workers start with the first ``map`` and stay for the next ones until ``close()`` (or the
    end of a ``with`` block), so later maps do not pay their start-up (importing Drake)."""

    def __init__(self, workers=2):
        require_int("workers", workers, 1)
        self.workers = int(workers)
        self.name = f"{self.workers} local processes"
        self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Stop the worker processes."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def map(
        self,
        function: Callable[[_Case], _Result],
        cases: Iterable[_Case],
        progress: Optional[Progress] = None,
    ) -> list[Union[_Result, CaseFailure]]:
        """``function(case)`` of each case, in order, or its ``CaseFailure``."""
        cases = list(cases)
        if self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                self.workers, mp_context=multiprocessing.get_context("spawn")
            )
        futures = {self._pool.submit(_run_case, function, case): i for i, case in enumerate(cases)}
        outcomes = _gather(
            concurrent.futures.as_completed(futures), futures.__getitem__, len(cases), progress
        )
        if any(not ok and value[0].startswith("BrokenProcessPool") for ok, value in outcomes):
            self.close()  # a worker died: start new ones for the next map
        return _collect(outcomes, cases)


class DaskExecutor:
    """Runs the cases on a Dask distributed cluster: ``address`` of its scheduler
    ("tcp://host:8786"), or a ``client`` (``distributed.Client``) to use as it is."""

    def __init__(self, address=None, client=None):
        from distributed import Client

        if (address is None) == (client is None):
            raise ValueError(
                "DaskExecutor needs exactly one of address (a scheduler address) and client"
            )
        if address is not None:
            require_str("address", address, nonempty=True)
        self._own_client = client is None
        self.client = client if client is not None else Client(address)
        self.name = f"Dask cluster at {self.client.scheduler.address}"

    def close(self) -> None:
        """Close the client this executor opened (one passed in stays open)."""
        if self._own_client:
            self.client.close()

    def map(
        self,
        function: Callable[[_Case], _Result],
        cases: Iterable[_Case],
        progress: Optional[Progress] = None,
    ) -> list[Union[_Result, CaseFailure]]:
        """``function(case)`` of each case, in order, or its ``CaseFailure``."""
        from distributed import as_completed

        cases = list(cases)
        futures = self.client.map(_run_case, [function] * len(cases), cases, pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        outcomes = _gather(
            as_completed(futures), lambda future: index[future.key], len(cases), progress
        )
        return _collect(outcomes, cases)


Executor = Union[InProcessExecutor, ProcessExecutor, DaskExecutor]
"""Any of the executors (each has ``name``, ``map`` and ``close``)."""


def make_executor(spec: str = "in-process") -> Executor:
    """The executor a command line names: "in-process", "processes" or "processes:N" (N local
    workers, default 2), or a Dask scheduler address ("tcp://host:8786")."""
    require_str("executor", spec, nonempty=True)
    if spec == "in-process":
        return InProcessExecutor()
    if spec == "processes" or spec.startswith("processes:"):
        count = spec.partition(":")[2] or "2"
        if not count.isdigit() or int(count) < 1:
            raise ValueError(f"executor must be processes:N with N >= 1, got {spec!r}")
        return ProcessExecutor(int(count))
    if "://" in spec:
        return DaskExecutor(address=spec)
    raise ValueError(
        f"executor must be 'in-process', 'processes[:N]' or a Dask scheduler address "
        f"('tcp://host:8786'), got {spec!r}"
    )


def failures(results: Iterable[object]) -> list[CaseFailure]:
    """The ``CaseFailure`` entries of ``map``'s results."""
    return [r for r in results if isinstance(r, CaseFailure)]
