"""How the distributed programs keep to the wall clock: ``SpinPacer`` never lets a tick run
early and sees when its loop is paused, ``CpuPinning`` restricts every thread (and, for a
spinning loop, keeps the others off its CPU), and bad settings name the field."""

import os
import signal
import threading
import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from continuum_drake.distributed import SpinPacer, TickMonitor
from continuum_drake.experiments.distributed import CpuPinning, DistributedConfig


def test_the_spin_pacer_holds_every_tick_to_the_wall_clock():
    builder = DiagramBuilder()
    pacer = builder.AddSystem(SpinPacer(2500))
    monitor = builder.AddSystem(TickMonitor(2500))  # after the pacer: it times the paced tick
    simulator = Simulator(builder.Build())  # unpaced: the pacer alone keeps time
    start = time.perf_counter()
    simulator.AdvanceTo(0.2)
    elapsed = time.perf_counter() - start
    assert monitor.statistics()["ticks"] == 501
    assert np.all(monitor.offsets >= pacer.origin)  # no tick before its time
    assert 0.19 < elapsed < 5.0
    with pytest.raises(ValueError, match="rate"):
        SpinPacer(0.0)
    with pytest.raises(ValueError, match="pause_threshold"):
        SpinPacer(2500, pause_threshold=0.0)


@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="needs POSIX interval timers")
def test_the_spin_pacer_sees_when_its_loop_is_paused():
    builder = DiagramBuilder()
    pacer = builder.AddSystem(SpinPacer(2500))
    simulator = Simulator(builder.Build())
    # Every 50 ms the loop sleeps 30 ms in a signal handler: one that lands in the spin loop
    # (most of the loop's time) is a pause.
    previous = signal.signal(signal.SIGALRM, lambda *_: time.sleep(0.03))
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.05, 0.05)
        simulator.AdvanceTo(0.5)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
    stats = pacer.statistics()
    assert stats["spin_pauses"] >= 1
    assert 29.0 < stats["spin_pause_max_ms"] < 200.0
    assert stats["spin_paused_ms"] >= stats["spin_pause_max_ms"]
    starts = pacer.pauses[:, 0] - pacer.origin
    assert np.all((starts > 0.0) & (starts < 1.5))


@pytest.fixture
def other_thread():
    """A thread started before the pinning, as BLAS's and LCM's are."""
    started, release = threading.Event(), threading.Event()

    def worker():
        started.set()
        release.wait(10)

    thread = threading.Thread(target=worker)
    thread.start()
    started.wait(10)
    yield thread
    release.set()
    thread.join()


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="CPU affinity is Linux's")
def test_pinning_restricts_every_thread_and_restores_them(other_thread):
    allowed = os.sched_getaffinity(0)
    with CpuPinning(min(allowed)):
        assert all(
            os.sched_getaffinity(tid) == {min(allowed)}
            for tid in map(int, os.listdir("/proc/self/task"))
        )
        assert os.sched_getaffinity(other_thread.native_id) == {min(allowed)}
    assert (
        os.sched_getaffinity(0) == allowed
        and os.sched_getaffinity(other_thread.native_id) == allowed
    )
    with CpuPinning(-1):  # leaves them alone
        assert os.sched_getaffinity(0) == allowed
    with pytest.raises(ValueError, match="cpu must be one of"):
        with CpuPinning(max(allowed) + 1000):
            pass


@pytest.mark.skipif(
    not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="needs Linux and two CPUs",
)
def test_a_spinning_loop_keeps_its_cpu_to_itself(other_thread):
    allowed = os.sched_getaffinity(0)
    cpu = max(allowed)
    with CpuPinning(cpu) as pinning:
        assert os.sched_getaffinity(other_thread.native_id) == {cpu}
        pinning.keep_cpu_to_caller()  # what a spinning master does before its run
        assert os.sched_getaffinity(0) == {cpu}
        assert os.sched_getaffinity(other_thread.native_id) == allowed - {cpu}
    assert (
        os.sched_getaffinity(0) == allowed
        and os.sched_getaffinity(other_thread.native_id) == allowed
    )


def test_bad_pacing_settings_name_the_field():
    with pytest.raises(ValueError, match="master_pacing"):
        DistributedConfig(master_pacing="nap")
    with pytest.raises(ValueError, match="cpu"):
        DistributedConfig(cpu=-2)
    assert (
        DistributedConfig().master_pacing == "sleep"
    )  # Drake's pacing unless asked: spinning takes a core
