"""Fault matrix of the teleoperation loop ("Never crash, fail safe"): packet loss up to 95%,
jitter up to 200 ms (reordering), outages up to 5 s and their combination, on both channels.

Each case runs experiment 3 (``unknown_obstacle``, 0.1 s one-way delay) and checks that

* every logged signal is finite and the displayed cable forces stay in [0, force_limit];
* the slave controller's command age is that of the newest packet delivered so far (computed
  here from the link's seeded packet fates), so an older packet is never applied after a newer
  one, even when jitter reorders them;
* the watchdog is on exactly when the command is stale (age beyond the timeout), the held
  command does not move while it is on, and after a trip it re-engages with the bounded ramp;
* across an outage longer than the timeout, the watchdog is on from outage start + timeout +
  one link period to outage end + delay, and off again by outage end + delay + a link period
  (+ jitter);
* tracking recovers after the last outage, and the felt force changes by at most 10% of the
  force limit per millisecond around every reconnection (cable forces logged every 1 ms).
"""

from dataclasses import dataclass, field

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from continuum_drake.experiments.teleoperation import DISTAL, experiment_config
from continuum_drake.network import LinkParams, NetworkLink
from continuum_drake.teleop import MakeTeleoperation
from continuum_drake.teleop.simulate import LOGGED_PORTS

DELAY = 0.1
"""One-way delay of every case [s] (the Houston-Clemson case)."""
EPS = 1e-9


@dataclass(frozen=True)
class Case:
    name: str
    duration: float
    master_to_slave: dict = field(default_factory=dict)
    slave_to_master: dict = field(default_factory=dict)
    track: bool = True
    """Check that tracking recovers at the end (not for 95% loss, which never recovers)."""


CATCH_UP = 1.5
"""Allowance for the slave to re-engage and settle after the last reconnection [s]."""

CASES = [
    Case("outage_1s", 6.0, dict(outages=((2.21, 3.21),)), dict(outages=((2.61, 3.61),))),
    Case("loss_95", 6.0, dict(loss=0.95, seed=3), dict(loss=0.95, seed=4), track=False),
    Case("jitter_200ms", 6.0, dict(jitter=0.2, seed=5), dict(jitter=0.2, seed=6)),
    Case("outage_5s", 11.0, dict(outages=((2.51, 7.51),)), dict(outages=((3.01, 8.01),))),
    Case(
        "combined",
        10.0,
        dict(loss=0.3, jitter=0.1, outages=((2.51, 4.01), (5.51, 6.01)), seed=7),
        dict(loss=0.3, jitter=0.1, outages=((4.51, 6.51),), seed=8),
    ),
]
QUICK = {"outage_1s"}
"""Cases short enough for the fast tier; the others are ``slow``."""


def fault_config(case, channel):
    return experiment_config(
        "unknown_obstacle",
        DELAY,
        duration=case.duration,
        channel=channel,
        master_to_slave=LinkParams(delay=DELAY, **case.master_to_slave),
        slave_to_master=LinkParams(delay=DELAY, **{"seed": 1, **case.slave_to_master}),
    )


@dataclass
class FaultRun:
    config: object
    times: np.ndarray
    signals: dict
    force_times: np.ndarray
    forces: np.ndarray
    """``cable_forces`` every 1 ms."""
    updates: dict
    """At every slave-controller update time t_j (``t``): the command ``age`` and ``command`` it
    reads, and its state before that update (``held`` command, ``watchdog``, ``reengaging``)."""
    controller: object


def simulate(config):
    loop = MakeTeleoperation(config)
    builder = DiagramBuilder()
    builder.AddNamedSystem("teleoperation", loop)
    loggers = {
        name: LogVectorOutput(loop.GetOutputPort(name), builder, config.log_period)
        for name in LOGGED_PORTS
        if loop.HasOutputPort(name)
    }
    force_logger = LogVectorOutput(loop.GetOutputPort("cable_forces"), builder, 0.001)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(config.simulator_config, simulator)
    controller = loop.GetSubsystemByName("slave_controller")
    layout = controller.state_layout()
    rate = config.slave_controller.rate
    rows = []

    def monitor(root_context):
        # Called after every step; a step ends at t_j before the events at t_j are handled.
        t = root_context.get_time()
        j = round(t * rate)
        if abs(t * rate - j) < 1e-6 and (not rows or j > rows[-1][0]):
            context = controller.GetMyContextFromRoot(root_context)
            x = context.get_discrete_state(controller.controller_state).CopyToVector()
            rows.append(
                (
                    j,
                    t,
                    controller.GetInputPort("command_age").Eval(context)[0],
                    np.array(controller.GetInputPort("command").Eval(context)),
                    x[layout["command"]],
                    x[layout["watchdog"]][0],
                    x[layout["reengaging"]][0],
                )
            )
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo(config.duration)
    context = simulator.get_context()
    signals, times = {}, None
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        times = log.sample_times() if times is None else times
        signals[name] = log.data().T
    force_log = force_logger.FindLog(context)
    updates = {
        key: np.array([row[k] for row in rows])
        for k, key in enumerate(("j", "t", "age", "command", "held", "watchdog", "reengaging"))
    }
    assert np.all(np.diff(updates["j"]) == 1)  # every controller update seen
    return FaultRun(
        config, times, signals, force_log.sample_times(), force_log.data().T, updates, controller
    )


RUNS = {}


def run(case, channel):
    """The run of a case, simulated once for all the tests that check it (a few MB each)."""
    key = (case.name, channel)
    if key not in RUNS:
        RUNS[key] = simulate(fault_config(case, channel))
    return RUNS[key]


def packets(params, duration):
    """(send times, delivery times) of the packets a ``NetworkLink`` with ``params`` delivers
    (lost ones and those sent in an outage left out), from its seeded packet fates."""
    link = NetworkLink(1, params)
    send = np.arange(int(duration * params.rate) + 1) / params.rate
    fates = [link.packet_fate(k) for k in range(send.size)]
    kept = np.array(
        [
            not lost and not any(a <= s < b for a, b in params.outages)
            for s, (lost, _) in zip(send, fates)
        ]
    )
    arrive = send + params.delay + np.array([jitter for _, jitter in fates])
    return send[kept], arrive[kept]


def expected_ages(params, duration, times):
    """(age of the newest packet delivered by each time, and whether a delivery falls within
    EPS of it: an ambiguous sample). Before the first delivery the age is t itself."""
    send, arrive = packets(params, duration)
    delivered = arrive[None, :] <= times[:, None]
    newest = np.where(delivered, send[None, :], -np.inf).max(axis=1)
    ages = np.where(np.isfinite(newest), times - newest, times)
    ambiguous = (np.abs(arrive[None, :] - times[:, None]) < EPS).any(axis=1)
    return ages, ambiguous


def reconnections(params):
    """Outage ends [s] of a link."""
    return [b for _, b in params.outages]


CASE_PARAMS = [
    pytest.param(
        case,
        channel,
        id=f"{case.name}-{channel}",
        marks=() if case.name in QUICK else pytest.mark.slow,
    )
    for case in CASES
    for channel in ("direct", "wave")
]


@pytest.mark.parametrize("case, channel", CASE_PARAMS)
def test_signals_finite_and_forces_within_limits(case, channel):
    r = run(case, channel)
    for name, values in r.signals.items():
        assert np.all(np.isfinite(values)), name
    limit = r.config.impedance.force_limit
    for forces in (r.signals["cable_forces"], r.forces):  # wave: the total displayed force
        assert forces.min() >= 0.0 and forces.max() <= limit + 1e-12


@pytest.mark.parametrize("case, channel", CASE_PARAMS)
def test_command_age_is_that_of_the_newest_packet_delivered(case, channel):
    """``NetworkLink`` holds the packet with the newest send time among those delivered: the
    send time t - age never decreases, so a packet older than one already received is never
    applied, however jitter orders their arrivals."""
    r = run(case, channel)
    u, params = r.updates, r.config.master_to_slave
    ages, ambiguous = expected_ages(params, r.config.duration, u["t"])
    np.testing.assert_allclose(u["age"][~ambiguous], ages[~ambiguous], atol=1e-9)
    sent = u["t"] - u["age"]
    assert np.all(np.diff(sent) >= -1e-9)
    assert np.all(u["age"] >= 0.0)
    if params.jitter > params.period:  # the jitter reorders packets: some arrive after a newer one
        _, arrive = packets(params, r.config.duration)
        later_first = np.minimum.accumulate(arrive[::-1])[::-1]  # earliest arrival from packet k on
        overtaken = arrive[:-1] > later_first[1:]
        assert overtaken.sum() > 5  # ... and the age check above shows they were never applied
    if (
        channel == "direct"
    ):  # after the first delivery, the command changes only when a newer packet arrives
        changed = np.any(np.diff(u["command"], axis=0) != 0, axis=1) & (
            u["t"][:-1] >= packets(params, 1.0)[1].min()
        )
        assert changed.any() and np.all(np.diff(sent)[changed] > 0)


@pytest.mark.parametrize("case, channel", CASE_PARAMS)
def test_watchdog_holds_stale_commands_and_reengages_with_a_bounded_ramp(case, channel):
    r = run(case, channel)
    u, controller, p = r.updates, r.controller, r.config.slave_controller
    timeout = r.config.slave_watchdog_timeout()
    # State after update j is row j + 1's; update j read row j's age and command.
    age, command = u["age"][:-1], u["command"][:-1]
    before, after = u["held"][:-1], u["held"][1:]
    watchdog, reengaging_before = u["watchdog"][1:], u["reengaging"][:-1]
    expected_stale = ~((age >= 0) & (age <= timeout))
    edge = np.abs(age - timeout) < EPS
    np.testing.assert_array_equal(watchdog[~edge], expected_stale[~edge].astype(float))
    stale = watchdog == 1.0
    np.testing.assert_array_equal(after[stale], before[stale])  # held, never applied
    limits = controller._limits
    target = command.reshape(-1, controller.N, 3).copy()
    target[:, :, 2] = np.clip(target[:, :, 2], limits[:, 0], limits[:, 1])
    target = target.reshape(-1, 3 * controller.N)
    direct = ~stale & (reengaging_before == 0)
    slew = controller._slew_step.ravel()  # the slew limit always holds
    gap = target - before
    slewed = np.where(gap > slew, before + slew, np.where(gap < -slew, before - slew, target))
    np.testing.assert_array_equal(after[direct], slewed[direct])  # no trip: applied at once
    assert np.all(np.abs(after - before)[~stale] <= slew + 1e-12)
    ramp = ~stale & (reengaging_before == 1)
    step = np.tile([p.reengage_rate, p.reengage_rate, p.reengage_axial_rate], controller.N) / p.rate
    assert np.all(np.abs(after[ramp] - before[ramp]) <= step + 1e-12)
    if stale.any():
        assert ramp.any()
    # The ramp ends: the last trip's re-engagement catches up with the commands.
    if case.track and stale.any():
        last_fresh = np.flatnonzero(stale)[-1] + 1
        caught_up = np.flatnonzero(
            (u["reengaging"][1:] == 0) & (np.arange(stale.size) >= last_fresh)
        )
        assert caught_up.size and u["t"][caught_up[0]] - u["t"][last_fresh] < CATCH_UP


def during(times, signal, start, end):
    window = (times >= start) & (times <= end)
    assert window.any(), (start, end)
    return signal[window]


@pytest.mark.parametrize(
    "case, channel", [c for c in CASE_PARAMS if c.values[0].master_to_slave.get("outages")]
)
def test_watchdog_on_and_off_times_across_outages(case, channel):
    r = run(case, channel)
    params, p, timeout = (
        r.config.master_to_slave,
        r.config.slave_controller,
        r.config.slave_watchdog_timeout(),
    )
    t, watchdog = r.times, r.signals["watchdog"][:, 0]
    h = 1.0 / p.rate + r.config.log_period  # a controller update, then the next log sample
    sends, arrive = packets(params, r.config.duration)
    ages, _ = expected_ages(params, r.config.duration, t)
    for a, b in params.outages:
        if b - a <= timeout + params.period:
            continue
        # On from outage start + timeout + one link period (the last packet before it was
        # sent at most a link period before) until the first packet after it arrives.
        back = arrive[
            sends >= b
        ].min()  # the first packet after it arrives (jitter: maybe not the first sent)
        assert back >= b + params.delay
        if not params.loss:  # it arrives by outage end + delay + a link period (+ jitter)
            assert back <= b + params.delay + params.period + params.jitter + EPS
        assert np.all(during(t, watchdog, a + timeout + params.period + h, back - EPS) == 1.0)
        # Off from then on, until the command next turns stale (loss), if it does.
        stale_again = t[(t > back) & (ages > timeout)]
        end = min(b + 1.0, stale_again[0] - EPS if stale_again.size else np.inf)
        assert np.all(during(t, watchdog, back + h, end) == 0.0)


def tracking_error(signals):
    """|slave bends - command| per coordinate, leaving out the distal V while it is commanded
    into the plane (the obstacle of experiment 3 blocks it there)."""
    error = np.abs(signals["slave_section_bends"] - signals["slave_command"])
    blocked = signals["slave_command"][:, 3 * DISTAL + 1] > 0
    error[blocked, 3 * DISTAL + 1] = 0.0
    return error


@pytest.mark.parametrize("case, channel", [c for c in CASE_PARAMS if c.values[0].track])
def test_tracking_recovers_and_reconnection_is_not_felt_as_a_jolt(case, channel):
    r = run(case, channel)
    config, t = r.config, r.times
    m2s, s2m = config.master_to_slave, config.slave_to_master
    ends = reconnections(m2s) + reconnections(s2m)
    recovered = max(ends, default=0.0) + m2s.delay + m2s.period + m2s.jitter + CATCH_UP
    assert recovered < config.duration - 0.5
    window = t >= recovered
    assert tracking_error(r.signals)[window].max() < 0.1
    limit = config.impedance.force_limit
    tf, forces = r.force_times, r.forces
    for b in ends:
        around = (tf > b - 0.05) & (tf < b + DELAY + m2s.period + m2s.jitter + 1.0)
        per_ms = np.abs(np.diff(forces[around], axis=0)).max()
        assert per_ms <= 0.1 * limit + 1e-9, b
