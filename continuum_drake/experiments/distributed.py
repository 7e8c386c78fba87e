"""2.2.9's experiments as two real-time programs over LCM: ``run_master`` (the HaptOct, its
scripted operator and the impedance display) and ``run_slave`` (the simulated OctArm, its
controller and surface), joined by ``continuum_drake.distributed``. ``continuum-drake master``
and ``continuum-drake slave`` call them (``continuum_drake.tools.cli``).

Each program builds its side with the in-process builders (``AddHaptOctMaster`` or
``AddOctArmSlave``) and its LCM channel, waits for its peer (publishing its own initial message
meanwhile, so the starting order does not matter), then runs paced to the wall clock and
returns a summary: the in-process experiment's figures that its side can compute, and the
real-time figures (tick lateness, messages, transport latency).
"""

import copy
import gc
import math
import os
import re
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Optional, TextIO

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from continuum_drake.browser import SliderIntent
from continuum_drake.data.recorder import recording_from
from continuum_drake.distributed import (
    DEFAULT_LCM_URL,
    AddMasterLcmChannel,
    AddSlaveLcmChannel,
    MessageReceiver,
    SpinPacer,
    TickMonitor,
)
from continuum_drake.distributed.systems import offset_clock
from continuum_drake.experiments.browser_operator import AddBrowserView, start_meshcat
from continuum_drake.experiments.hardware import mpc_summary, sensing_summary, wait_for_devices
from continuum_drake.experiments.teleoperation import EXPERIMENTS, experiment_config, summarize
from continuum_drake.hardware.drivers import HaptOctSerial, OctArmValves
from continuum_drake.kinematics import tendon_lengths
from continuum_drake.sensing import SENSING
from continuum_drake.simulation import one_blas_thread, run_diagram
from continuum_drake.slave import SlaveControllerParams
from continuum_drake.teleop import (
    CHANNEL_CONFIGS,
    AddHaptOctMaster,
    AddOctArmSlave,
    TeleopConfig,
    TeleopRun,
    channel_config,
    rest_command,
    slave_model,
)
from continuum_drake.teleop.recording import teleoperation_recording
from continuum_drake.validation import (
    require,
    require_choice,
    require_fields,
    require_int,
    require_nonnegative,
    require_rate,
    require_str,
    require_time,
)

SIDES = ("master", "slave")
OPERATORS = ("scripted", "browser")
DISTRIBUTED_CHANNELS = tuple(name for name, cls in CHANNEL_CONFIGS.items() if cls.runs_distributed)


PACINGS = ("spin", "sleep")
"""``DistributedConfig.master_pacing``'s choices."""


ROUND_TRIPS_BEFORE_RUN = 4
"""Round trips (``ClockOffsetEstimator`` samples) a program measures, after finding its peer,
before it checks the clock offset and runs."""


REFUSAL_LINGER = 1.0
"""How long a program that refuses the clock offset keeps answering its peer before it exits [s]
(so that the peer can measure it and refuse too)."""


def clock_offset_limit(config: TeleopConfig) -> float:
    """The largest clock offset [s] a session accepts: the watchdog's margin less the longer
    packet period of the two links. Every age a watchdog reads is off by the offset, and the
    margin must keep more than a period (``LinkParams.check_watchdog_margin``)."""
    periods = max(config.master_to_slave.period, config.slave_to_master.period)
    return config.slave_controller.watchdog_margin - periods


class ClockSkew(RuntimeError):
    """The two machines' clocks differ by more than the session allows, or may do so: the
    measured ``offset`` [s] (the peer's clock minus this one) plus its ``bound`` [s] exceeds
    ``margin`` [s] (``clock_offset_limit``: the watchdog's margin less a packet period). The
    emulated delay is kept on the sender's clock, so such a skew would add to it or take from it
    beyond what the watchdogs allow. ``statistics``: the receiver's."""

    def __init__(
        self, message: str, offset: float, bound: float, margin: float, statistics: dict
    ) -> None:
        super().__init__(message)
        self.offset, self.bound, self.margin = float(offset), float(bound), float(margin)
        self.statistics = dict(statistics)


class PeerTimeout(TimeoutError):
    """The other program did not answer within ``DistributedConfig.wait_timeout``: ``waited``
    [s] and the receiver's ``statistics`` (what did arrive) say what happened."""

    def __init__(
        self, message: str, waited: float = 0.0, statistics: Optional[dict] = None
    ) -> None:
        super().__init__(message)
        self.waited = float(waited)
        self.statistics = {} if statistics is None else dict(statistics)


@dataclass
class DistributedConfig:
    """One side's settings (both sides of a session should agree on everything but the side)."""

    experiment: str = "unknown_obstacle"
    """One of ``experiments.teleoperation.EXPERIMENTS``."""
    delay: float = 0.1
    """Emulated one-way delay [s], each way, on top of the real transport."""
    jitter: float = 0.0
    """Emulated extra delay per message, uniform in [0, jitter] [s]."""
    loss: float = 0.0
    """Emulated probability that a message is lost, in [0, 1)."""
    seed: int = 0
    """Seed of the emulated jitter and loss (master -> slave uses seed, the way back seed + 1)."""
    duration: Optional[float] = None
    """Run length [s] after the peer is found (None: the experiment's own)."""
    lcm_url: str = DEFAULT_LCM_URL
    """LCM URL (``udpm://group:port?ttl=0`` keeps messages on this machine)."""
    session_id: int = 1
    """Both programs of a session use the same id; messages of other sessions are rejected."""
    wait_timeout: float = 30.0
    """How long to wait for the peer before giving up [s]."""
    rest_timeout: float = 2.0
    """Slave: stale commands for longer than this [s] return the arm to rest."""
    fade_time: float = 0.5
    """Master: time for the displayed forces to fade out (or back in) without feedback [s]."""
    master_poll_rate: float = 1250.0
    """Rate at which the master's receiver handles and delivers messages [Hz] (every second
    2.5 kHz tick: no extra simulator steps)."""
    slave_poll_rate: float = 2000.0
    """The same on the slave (four per 2 ms plant step)."""
    master_pacing: str = "sleep"
    """Master: how its 2.5 kHz loop keeps to the wall clock: "sleep" (Drake's
    ``Simulator.set_target_realtime_rate(1)``, which sleeps between ticks) or "spin"
    (``SpinPacer``: busy-waits for each tick; far less late, but it takes a core of its own, so
    use it where the slave and everything else have another). The slave always sleeps."""
    cpu: int = -1
    """Run the program on this CPU only (Linux ``sched_setaffinity``, ``CpuPinning``; -1:
    wherever the OS puts it). Master and slave on one machine: give each its own. A spinning
    master keeps its CPU to itself during the run: its other threads (LCM's receive thread)
    move to the remaining CPUs."""
    late_threshold: float = 0.002
    """A tick later than this [s] counts as late."""
    log_period: float = 0.01
    """Sampling period of the logged signals [s]."""
    channel: str = "direct"
    """The name of a channel that runs across processes (``DISTRIBUTED_CHANNELS``): ``"direct"``
    (position forward, error back, 2.2.6) or ``"model_mediated"`` (the slave sends its
    environment model; the master renders it locally), with its default parameters. The wave
    channel needs wave variables both ways at the haptic rate and is in-process only."""
    operator: str = "scripted"
    """Master: who holds the HaptOct: the experiment's scripted ``Operator`` ("scripted") or a
    person at a browser moving Meshcat sliders ("browser", ``browser.SliderIntent``)."""
    meshcat_port: int = 0
    """Master with the browser operator: Meshcat's port (0: the first free from 7000)."""
    haptoct: str = ""
    """Master: the serial device of a real HaptOct (``hardware.HaptOctSerial``; "": simulated)."""
    octarm: str = ""
    """Slave: the serial device of a real OctArm's regulators (``hardware.OctArmValves``; "":
    simulated)."""
    sensing: str = "ground_truth"
    """Slave: what its loops read (``sensing.SENSING``); "estimated" runs the state and contact
    estimators (on a real OctArm: on its encoders, pressures and IMUs)."""
    law: str = "pd"
    """Slave: the slave controller's law (``control_settings.LAWS``): "pd" or "mpc", whose
    deadline is the controller period (``SlaveControllerParams.for_real_time``)."""
    feedforward: str = "none"
    """Slave: the PD's model feed-forward (``slave.FEEDFORWARDS``)."""
    bag: str = ""
    """Record this program's side as a rosbag2 folder here (MCAP; "": none; docs/data.md)."""
    foxglove_port: int = -1
    """Serve the recorded topics live to Foxglove on this port (-1: none; 0: a free one)."""
    clock_offset: float = 0.0
    """Emulated error of this program's wall clock [s], added to every time it sends and
    receives: two programs on one machine then behave as two machines whose clocks differ (to
    try the skew check). 0 on real machines."""

    def __post_init__(self):
        require_fields(self)
        require_choice("experiment", self.experiment, EXPERIMENTS)
        require_nonnegative("delay", self.delay)
        require_nonnegative("jitter", self.jitter)
        require("loss", self.loss, lambda x: 0 <= x < 1, "a probability in [0, 1)")
        require_int("seed", self.seed, 0)
        if self.duration is not None:
            require_time("duration", self.duration)
        require_str("lcm_url", self.lcm_url, nonempty=True)
        match = re.fullmatch(r"udpm://(\d{1,3}(?:\.\d{1,3}){3}):(\d+)(\?.*)?|memq://", self.lcm_url)
        if match is None or (match.group(2) is not None and not 0 < int(match.group(2)) < 65536):
            raise ValueError(
                f"lcm_url must be udpm://A.B.C.D:PORT[?ttl=N] (PORT in 1..65535) or memq://, "
                f"got {self.lcm_url!r}"
            )
        require_int("session_id", self.session_id, 0, 2**63 - 1)
        for name in ("wait_timeout", "fade_time", "late_threshold", "log_period"):
            require_time(name, getattr(self, name))
        for name in ("master_poll_rate", "slave_poll_rate"):
            require_rate(name, getattr(self, name))
        require_time("rest_timeout", self.rest_timeout, zero=True)
        require_choice("channel", self.channel, DISTRIBUTED_CHANNELS)
        require_choice("master_pacing", self.master_pacing, PACINGS)
        require_int("cpu", self.cpu, -1)
        require_choice("operator", self.operator, OPERATORS)
        require_int("meshcat_port", self.meshcat_port, 0, 65535)
        require_str("haptoct", self.haptoct)
        require_str("octarm", self.octarm)
        require_choice("sensing", self.sensing, SENSING)
        SlaveControllerParams(law=self.law, feedforward=self.feedforward)  # checks both
        if self.octarm and channel_config(self.channel).renders_locally:
            if self.sensing != "estimated":
                raise ValueError(
                    f"sensing must be 'estimated' with a real OctArm (octarm set) and channel "
                    f"{self.channel!r}: its regulators measure no section bends or contact forces"
                )
        require("clock_offset", self.clock_offset, lambda x: abs(x) <= 3600.0, "within 1 hour")
        recording_from(self.bag, self.foxglove_port)  # checks both
        if self.haptoct and self.operator == "browser":
            raise ValueError(
                "operator must be 'scripted' with a real HaptOct (haptoct set): "
                "the person holds the device"
            )
        if self.delay + self.jitter >= 4.0:
            raise ValueError(
                f"delay + jitter must be below 4 s (messages older than 5 s are rejected), "
                f"got {self.delay + self.jitter}"
            )

    def teleop_config(self) -> TeleopConfig:
        """The in-process experiment's ``TeleopConfig`` with this session's link and watchdogs."""
        config = experiment_config(self.experiment, self.delay, self.duration, self.seed)
        return replace(
            config,
            with_slave=True,
            channel=channel_config(self.channel),
            master_to_slave=replace(config.master_to_slave, jitter=self.jitter, loss=self.loss),
            slave_to_master=replace(config.slave_to_master, jitter=self.jitter, loss=self.loss),
            slave_controller=replace(
                config.slave_controller, rest_timeout=self.rest_timeout
            ).for_real_time(self.law, self.feedforward),
            sensing=self.sensing,
            surface=None if self.octarm else config.surface,
            recording=recording_from(self.bag, self.foxglove_port),
        )


def _say(stream, text):
    print(text, file=stream, flush=True)


def wait_for_peer(
    side: str,
    receiver: MessageReceiver,
    hello: Callable[[], Any],
    period: float,
    config: DistributedConfig,
    margin: float,
    stream: TextIO,
) -> float:
    """Publish ``hello()`` every ``period`` s until ``receiver`` has accepted a message of the
    peer and measured ``ROUND_TRIPS_BEFORE_RUN`` round trips of the clock offset; returns the
    wait [s]. Raises ``PeerTimeout`` when that takes longer than ``config.wait_timeout``, and
    ``ClockSkew`` when the measured offset plus its bound exceeds ``margin`` [s]."""
    peer = "slave" if side == "master" else "master"
    _say(
        stream,
        f"{side}: waiting for the {peer} on {config.lcm_url} (session {config.session_id}, "
        f"timeout {config.wait_timeout:g} s) ...",
    )
    start = time.monotonic()
    next_hello, found = start, False
    estimate = receiver.clock_offset
    while True:
        now = time.monotonic()
        if now >= next_hello:
            hello()
            next_hello += period
        receiver.wait_for_datagram(min(period, next_hello - time.monotonic()))
        if receiver.accept_pending() and not found:
            found = True
            _say(stream, f"{side}: {peer} found after {time.monotonic() - start:.1f} s")
        if found and estimate.samples >= ROUND_TRIPS_BEFORE_RUN:
            waited = time.monotonic() - start
            try:
                check_clock_offset(side, receiver, margin, stream)
            except ClockSkew:
                # Answer a little longer, so that the peer measures its round trips too and
                # refuses by name rather than waiting for a peer that has gone.
                linger_end = time.monotonic() + REFUSAL_LINGER
                while time.monotonic() < linger_end:
                    hello()
                    receiver.wait_for_datagram(period)
                    receiver.accept_pending()
                raise
            _say(stream, f"{side}: running")
            return waited
        if now - start > config.wait_timeout:
            counts = receiver.counts
            why = (
                f"the {peer} answers but echoes none of this program's messages: it rejects "
                "them (its summary says why)"
                if found
                else f"no {peer} answered"
            )
            if counts.rejected["future"] or counts.rejected["stale"]:
                why += (
                    f" (messages were rejected for their send times: the {peer}'s clock may "
                    "differ from this one by more than a second)"
                )
            raise PeerTimeout(
                f"{side}: {why} on {config.lcm_url} within {config.wait_timeout:g} s "
                f"({counts.received} messages received, {counts.rejected_total} rejected: "
                f"{ {k: v for k, v in counts.rejected.items() if v} })",
                waited=now - start,
                statistics=receiver.statistics(),
            )


def check_clock_offset(side: str, receiver: MessageReceiver, margin: float, stream: TextIO) -> None:
    """Say the clock offset ``receiver`` measured; raise ``ClockSkew`` when it may exceed
    ``margin`` [s] (offset plus its bound: the check fails safe)."""
    offset, bound = receiver.clock_offset.offset, receiver.clock_offset.bound
    _say(
        stream,
        f"{side}: the peer's clock minus this one: {1e3 * offset:+.1f} ms "
        f"(+- {1e3 * bound:.1f} ms, {receiver.clock_offset.samples} round trips)",
    )
    if not abs(offset) + bound <= margin:
        raise ClockSkew(
            f"{side}: the peer's clock differs from this one by {1e3 * offset:+.1f} ms (+- "
            f"{1e3 * bound:.1f} ms), more than the watchdog's margin allows ({1e3 * margin:.0f} "
            "ms: slave_controller.watchdog_margin less a packet period): synchronise the clocks "
            "(PTP or NTP)",
            offset,
            bound,
            margin,
            receiver.statistics(),
        )


class _Progress:
    """One line per simulated second on ``stream``: time and messages (cheap: it runs inside the
    real-time loop)."""

    def __init__(self, side, receiver, stream):
        self.side, self.receiver, self.stream = side, receiver, stream

    def __call__(self, t, duration):
        c = self.receiver.counts
        _say(
            self.stream,
            f"  {self.side}: {t:5.1f} / {duration:.1f} s  received {c.accepted} "
            f"(rejected {c.rejected_total}, lost {c.lost})",
        )


def _run(side, builder, ports, receiver, encoder, lcm, rate, config, teleop, stream, pinning):
    """Log ``ports`` ({name: OutputPort}), wait for the peer, then run the diagram paced to the
    wall clock (a spinning master keeps the CPU of ``pinning``, a ``CpuPinning`` or None, to
    itself); returns (times, {name: (T, n) samples}, wall time, waited, realtime statistics,
    link statistics)."""
    loggers = {
        name: LogVectorOutput(port, builder, config.log_period) for name, port in ports.items()
    }
    # Whatever ends the run (no peer, Ctrl-C, an error) leaves a finished bag.
    with teleoperation_recording(builder, ports, slave_model(teleop), teleop.recording):
        spin = side == "master" and config.master_pacing == "spin"
        # The pacer before the monitor: the monitor times the paced tick.
        pacer = builder.AddNamedSystem("spin_pacer", SpinPacer(rate)) if spin else None
        monitor = builder.AddNamedSystem("tick_monitor", TickMonitor(rate, config.late_threshold))
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        encoder_context = encoder.GetMyContextFromRoot(context)

        def hello():
            lcm.Publish(
                channel=encoder.spec.channel, buffer=encoder.message(encoder_context).encode()
            )

        margin = clock_offset_limit(teleop)
        try:
            waited = wait_for_peer(
                side, receiver, hello, teleop.master_to_slave.period, config, margin, stream
            )
        except (PeerTimeout, ClockSkew):
            receiver.close()
            raise
        gc.collect()
        gc.freeze()  # the objects built so far are never collected: shorter pauses in the run
        try:
            paced = copy.copy(teleop.simulator_config)
            paced.target_realtime_rate = 0.0 if spin else 1.0
            if spin and pinning is not None:
                # LCM's receive thread would wait for the spinner's time slice there: milliseconds
                pinning.keep_cpu_to_caller()
            with one_blas_thread():
                stats = run_diagram(
                    diagram,
                    teleop.duration,
                    paced,
                    context=context,
                    progress=_Progress(side, receiver, stream),
                )
        finally:
            gc.unfreeze()
            receiver.close()
    realtime = monitor.statistics()
    if pacer is not None:
        realtime.update(pacer.statistics())
    realtime["real_time_factor"] = stats.real_time_factor
    links = receiver.statistics()
    links["messages_sent"] = encoder.sent
    offset = abs(receiver.clock_offset.offset) + receiver.clock_offset.bound
    links["clock_offset_within_margin"] = bool(offset <= margin)
    times, signals = _signals(loggers, stats.simulator.get_context())
    return times, signals, stats.wall_time, waited, realtime, links


def _signals(loggers, context):
    signals, times = {}, None
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        times = log.sample_times() if times is None else times
        signals[name] = log.data().T
    return times, signals


def _round(summary):
    return {
        k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else v)
        for k, v in summary.items()
    }


def run_master(
    config: Optional[DistributedConfig] = None,
    key: Optional[bytes] = None,
    stream: Optional[TextIO] = None,
    pinning: Optional["CpuPinning"] = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray], np.ndarray]:
    """Run the master program of ``config`` (``DistributedConfig``) with the shared ``key``
    (bytes or None), inside ``pinning`` (the ``CpuPinning`` it runs in, or None); returns
    (summary dict, {signal: (T, n) array}, times [s])."""
    config = DistributedConfig() if config is None else config
    stream = sys.stderr if stream is None else stream
    teleop = config.teleop_config()
    lcm = DrakeLcm(config.lcm_url)
    meshcat = device = None
    if config.operator == "browser":
        meshcat = start_meshcat(config.meshcat_port or None)
        teleop = replace(teleop, intent=SliderIntent(meshcat, initial=teleop.intent(0.0)[0]))
    if config.haptoct:
        device = HaptOctSerial(config.haptoct, impedance=teleop.impedance)
    builder = DiagramBuilder()
    master = AddHaptOctMaster(builder, teleop, device)
    channel = AddMasterLcmChannel(
        builder,
        master,
        lcm,
        teleop,
        config.session_id,
        key,
        fade_time=config.fade_time,
        poll_rate=config.master_poll_rate,
        clock=offset_clock(config.clock_offset),
    )
    receiver = channel.feedback_receiver
    if channel.model_rendering is not None:
        displayed = master.displayed_forces(channel.model_rendering.cable_force_sum)
    elif master.simulated:
        displayed = channel.feedback_watchdog.GetOutputPort("cable_forces")
    else:
        displayed = master.displayed_forces()
    ports = {
        "cable_forces": displayed,
        "impedance_forces": master.displayed_forces(),
        "master_configuration": master.haptoct_device.GetOutputPort("configuration"),
        "master_cable_lengths": master.haptoct_device.GetOutputPort("cable_lengths"),
        "master_command": master.master_kinematics.GetOutputPort("command"),
        "felt_slave_error": channel.error_to_master.get_output_port(0),
        "contact_force": receiver.GetOutputPort("contact_force"),
        "slave_configuration": receiver.GetOutputPort("configuration"),
        "slave_watchdog": receiver.GetOutputPort("watchdog"),
        "feedback_age": receiver.GetOutputPort("age"),
        "feedback_watchdog": channel.feedback_watchdog.GetOutputPort("watchdog"),
    }
    if channel.model_rendering is not None:
        ports["rendered_model"] = channel.model_rendering.model_renderer.GetOutputPort(
            "rendered_model"
        )
        ports["environment_model"] = receiver.GetOutputPort("model")
        ports["model_forces"] = channel.model_rendering.model_renderer.GetOutputPort("cable_forces")
    if master.operator is not None:
        ports["hand_force"] = master.operator.GetOutputPort("force")
    else:
        ports["haptoct_link_status"] = device.GetOutputPort("link_status")
    if meshcat is not None:
        AddBrowserView(
            builder,
            meshcat,
            ports["master_configuration"],
            receiver.GetOutputPort("configuration"),
            displayed,
        )
        _say(stream, f"master: the operator's page is {meshcat.web_url()}")
    try:
        if device is not None:
            wait_for_devices([device], config.wait_timeout, stream)
        times, signals, wall, waited, realtime, links = _run(
            "master",
            builder,
            ports,
            receiver,
            channel.command_encoder,
            lcm,
            teleop.haptic_rate,
            config,
            teleop,
            stream,
            pinning,
        )
    finally:
        if device is not None:
            device.close()
    run = TeleopRun(teleop, times, signals, wall, slave_model(teleop))
    summary = summarize(run)
    stale = signals["feedback_watchdog"][:, 0] > 0.5
    summary.update(
        {
            "side": "master",
            "experiment": config.experiment,
            "one_way_delay_s": config.delay,
            "duration_s": teleop.duration,
            "waited_for_peer_s": waited,
            "feedback_stale_s": float(stale.sum() * config.log_period),
        }
    )
    if "model_forces" in signals:
        # What the model rendered, before the feedback watchdog faded it.
        summary["max_model_force_N"] = float(signals["model_forces"].max())
    summary.update(realtime)
    summary.update(links)
    return _round(summary), signals, times


def run_slave(
    config: Optional[DistributedConfig] = None,
    key: Optional[bytes] = None,
    stream: Optional[TextIO] = None,
    pinning: Optional["CpuPinning"] = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray], np.ndarray]:
    """Run the slave program of ``config`` (``DistributedConfig``) with the shared ``key``,
    inside ``pinning`` (or None); returns (summary dict, {signal: (T, n) array}, times [s])."""
    config = DistributedConfig() if config is None else config
    stream = sys.stderr if stream is None else stream
    teleop = config.teleop_config()
    lcm = DrakeLcm(config.lcm_url)
    builder = DiagramBuilder()
    valves = None
    if config.octarm:
        model = slave_model(teleop)
        rest = np.concatenate([tendon_lengths(0.0, 0.0, s.length, s.d) for s in model.sections])
        valves = OctArmValves(config.octarm, rest, teleop.muscles)
    slave = AddOctArmSlave(builder, teleop, valves)
    channel = AddSlaveLcmChannel(
        builder,
        slave,
        lcm,
        teleop,
        config.session_id,
        key,
        poll_rate=config.slave_poll_rate,
        clock=offset_clock(config.clock_offset),
    )
    receiver = channel.command_receiver
    ports = {
        "slave_command": receiver.GetOutputPort("command"),
        "command_age": receiver.GetOutputPort("age"),
        "held_command": slave.slave_controller.GetOutputPort("held_command"),
        "watchdog": slave.slave_controller.GetOutputPort("watchdog"),
        "slave_tendon_lengths": slave.tendon_lengths(),
        "pressures": slave.pressure_saturation.get_output_port(0),
    }
    if slave.octarm is not None:
        ports["slave_section_bends"] = slave.octarm.GetOutputPort("section_bends")
        ports["slave_state"] = slave.octarm.GetOutputPort("state")
    else:
        ports["octarm_link_status"] = valves.GetOutputPort("link_status")
        ports["imu_sequence"] = valves.GetOutputPort("imu_sequence")
    if slave.sensing is not None:
        ports["estimated_state"] = slave.sensing.ports["state"]
        ports["estimated_contact_forces"] = slave.sensing.ports["contact_forces"]
    if channel.environment_estimation is not None:
        estimator = channel.environment_estimation.environment_estimator
        ports["environment_model"] = estimator.GetOutputPort("model")
    if slave.surface is not None:
        ports["contact_force"] = slave.surface.GetOutputPort("contact_force")
    for name in ("mpc_solve_time", "mpc_fallback"):
        if name in slave.ports():
            ports[name] = slave.ports()[name]
    try:
        if valves is not None:
            wait_for_devices([valves], config.wait_timeout, stream)
        times, signals, _, waited, realtime, links = _run(
            "slave",
            builder,
            ports,
            receiver,
            channel.feedback_encoder,
            lcm,
            teleop.slave_controller.rate,
            config,
            teleop,
            stream,
            pinning,
        )
    finally:
        if valves is not None:
            valves.close()
    model = slave.model
    held = signals["held_command"].reshape(len(times), model.num_sections, 3)
    rest = rest_command(model).reshape(model.num_sections, 3)
    summary = {
        "side": "slave",
        "experiment": config.experiment,
        "one_way_delay_s": config.delay,
        "duration_s": teleop.duration,
        "waited_for_peer_s": waited,
        "finite": bool(all(np.all(np.isfinite(x)) for x in signals.values())),
        "watchdog_s": float((signals["watchdog"][:, 0] > 0.5).sum() * config.log_period),
        "final_distance_from_rest": float(np.abs(held[-1] - rest).max()),
    }
    if "contact_force" in signals:
        contact = signals["contact_force"][:, 0]
        summary["max_contact_force_N"] = float(contact.max())
        summary["contact_time_fraction"] = float((contact > 0).mean())
    summary.update(sensing_summary(signals))
    summary.update(mpc_summary(signals))
    summary["sensing"] = config.sensing
    summary["law"], summary["feedforward"] = config.law, config.feedforward
    summary["octarm"] = config.octarm or "simulated"
    summary.update(realtime)
    summary.update(links)
    return _round(summary), signals, times


def _threads():
    """The ids of this process's threads (Linux: /proc/self/task)."""
    return [int(tid) for tid in os.listdir("/proc/self/task")]


class CpuPinning:
    """Inside it (a context manager), every thread of this process runs on CPU ``cpu`` only
    (one of those the process may use; -1 leaves every thread alone); the CPUs they had are
    restored after. ``keep_cpu_to_caller()`` then moves every other thread (BLAS workers, LCM's
    receive thread) to the process's other CPUs, so that none waits for a loop spinning on
    ``cpu``. Linux only (``os.sched_setaffinity``)."""

    def __init__(self, cpu: int):
        require_int("cpu", cpu, -1)
        self.cpu, self.allowed = cpu, None

    def __enter__(self):
        if self.cpu < 0:
            return self
        if not hasattr(os, "sched_setaffinity") or not os.path.isdir("/proc/self/task"):
            raise ValueError("cpu: pinning a program to a CPU needs Linux (os.sched_setaffinity)")
        allowed = os.sched_getaffinity(0)
        if self.cpu not in allowed:
            raise ValueError(
                f"cpu must be one of the CPUs this process may use {sorted(allowed)}, "
                f"got {self.cpu}"
            )
        self.allowed = allowed
        self._place({self.cpu}, {self.cpu})
        return self

    def keep_cpu_to_caller(self) -> None:
        """Moves the process's other threads off ``cpu`` (where it has other CPUs)."""
        if self.allowed is not None:
            self._place({self.cpu}, (self.allowed - {self.cpu}) or {self.cpu})

    def _place(self, mine, others):
        caller = threading.get_native_id()
        for tid in _threads():
            try:
                os.sched_setaffinity(tid, mine if tid == caller else others)
            except ProcessLookupError:  # a thread that ended meanwhile
                pass

    def __exit__(self, *exc):
        if self.allowed is not None:
            self._place(self.allowed, self.allowed)
            self.allowed = None
        return False


def run_side(
    side: str,
    config: Optional[DistributedConfig] = None,
    key: Optional[bytes] = None,
    stream: Optional[TextIO] = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray], np.ndarray]:
    """``run_master`` or ``run_slave`` by name (one of ``SIDES``), all of it on ``config.cpu``."""
    require_choice("side", side, SIDES)
    config = DistributedConfig() if config is None else config
    with CpuPinning(config.cpu) as pinning:
        return (run_master if side == "master" else run_slave)(config, key, stream, pinning)
