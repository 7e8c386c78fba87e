"""The nonlinear check of ``continuum_drake.model_mediated_stability``: experiment 3's
model-mediated loop with the operator pressing the distal section into the obstacle, at a drift
gain below and above the linear model's critical one (with kappa measured on the nonlinear
slave, ``slave_shortfall``).

The check sees the loop the linear model describes, so the renderer's limits that model does not
have are lifted here: no drift tolerance, a 100 rad/s offset rate, 20 N force limit and 1 rad drift limit.
"""

from dataclasses import replace

import numpy as np

from continuum_drake.experiments.teleoperation import DISTAL, experiment_config
from continuum_drake.model_mediated_stability import ContactPoint, critical_drift_gain, slave_shortfall
from continuum_drake.network import LinkParams
from continuum_drake.params import HAPTIC_RATE
from continuum_drake.teleop import SweepIntent, simulate_teleoperation
from continuum_drake.teleop.builders import rest_command, slave_model

PRESS_BEND = 0.27
"""How far the operator bends the master's distal section towards +v, into the obstacle [rad]."""
LINK_TICKS = 96
"""Model updates every 96 haptic ticks (26.04 Hz)."""


def press_config(delay, drift_gain=None, duration=16.0, rate=HAPTIC_RATE / LINK_TICKS, lifted=True):
    """Experiment 3 over the model-mediated channel, the operator pressing the distal section
    ``PRESS_BEND`` towards the obstacle from 0.5 s; links at ``rate`` with ``delay`` rounded to
    whole haptic periods; with ``lifted`` the renderer limits the linear model lacks are lifted."""
    h = 1.0 / HAPTIC_RATE
    delay = round(delay / h) * h
    base = experiment_config("unknown_obstacle", delay, duration=duration, channel="model_mediated")
    renderer = base.model_renderer
    if drift_gain is not None:
        renderer = replace(renderer, drift_gain=drift_gain)
    if lifted:
        renderer = replace(renderer, drift_tolerance=0.0, offset_rate=100.0, force_limit=20.0, drift_limit=1.0)
    return replace(base, intent=SweepIntent(DISTAL, theta=PRESS_BEND, period=1e9, start=0.5, ramp=1.0),
                   model_renderer=renderer, master_to_slave=LinkParams(rate=rate, delay=delay, seed=0),
                   slave_to_master=LinkParams(rate=rate, delay=delay, seed=1))


def press_contact_point(config):
    """The ``ContactPoint`` of the press: normal +v, kappa measured on the slave around the
    commanded bend (``slave_shortfall``)."""
    command = rest_command(slave_model(config))
    command[3 * DISTAL + 1] = PRESS_BEND - 0.01
    return ContactPoint(normal=(0.0, 1.0), kappa=slave_shortfall(config, command))


def drift_check(config, window=4.0):
    """Run ``config`` (``press_config``) in full; the rendered wall offset's peak-to-peak [rad]
    in consecutive ``window`` s windows from 4 s, and whether it settles (the last window's below
    5% of the first's)."""
    run = simulate_teleoperation(config)
    t, offset = run.times, run.signals["rendered_model"][:, 3]
    starts = np.arange(4.0, config.duration - window + 1e-9, window)
    spans = [float(np.ptp(offset[(t >= a) & (t < a + window)])) for a in starts]
    return {"window_s": window, "offset_peak_to_peak_rad": spans,
            "settles": bool(spans[-1] < 0.05 * spans[0])}


def check_around_critical(delay, point, factors=(0.5, 2.0), duration=16.0):
    """``drift_check`` at ``factors`` times the critical drift gain at ``delay`` (26 Hz updates);
    returns (critical gain, [{factor, gain, settles, offset_peak_to_peak_rad}])."""
    critical = critical_drift_gain(press_config(delay), point, high=500.0)
    rows = []
    for factor in factors:
        result = drift_check(press_config(delay, factor * critical, duration))
        rows.append({"factor": factor, "drift_gain": factor * critical, **result})
    return critical, rows
