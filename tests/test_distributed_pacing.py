"""How the distributed programs keep to the wall clock: ``SpinPacer`` never lets a tick run
early, ``pin_to_cpu`` restricts the process, and bad settings name the field."""

import os
import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from continuum_drake.distributed import SpinPacer, TickMonitor
from continuum_drake.experiments.distributed import DistributedConfig, pin_to_cpu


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


def test_pinning_restricts_the_process_to_one_cpu():
    allowed = os.sched_getaffinity(0)
    try:
        pin_to_cpu(min(allowed))
        assert os.sched_getaffinity(0) == {min(allowed)}
        pin_to_cpu(-1)  # leaves it alone
        assert os.sched_getaffinity(0) == {min(allowed)}
    finally:
        os.sched_setaffinity(0, allowed)
    with pytest.raises(ValueError, match="cpu must be one of"):
        pin_to_cpu(max(allowed) + 1000)


def test_bad_pacing_settings_name_the_field():
    with pytest.raises(ValueError, match="master_pacing"):
        DistributedConfig(master_pacing="nap")
    with pytest.raises(ValueError, match="cpu"):
        DistributedConfig(cpu=-2)
    assert DistributedConfig().master_pacing == "spin"
