"""The LeafSystems at a program's network boundary: ``MessageEncoder`` (vector inputs -> a signed
LCM message for Drake's ``LcmPublisherSystem``), ``MessageReceiver`` (a raw ``DrakeLcm``
subscription -> checked messages -> the emulated wide-area link -> held vector outputs) and
``FeedbackWatchdog`` (the master's fail-safe), ``SpinPacer`` (keeps a fast loop on the wall
clock by spinning) and ``TickMonitor`` (how late a real-time loop's ticks run).

These systems talk to the outside world: their socket inbox, the emulated link's packets in
flight, the counters and the timing samples live in the system, as Drake's own LCM systems keep
their received message; what the rest of the diagram reads (the delivered values and their age)
is discrete state in the Context. One such system serves one simulation at a time.
"""

import math
import secrets
import time
from collections.abc import Callable, Sequence
from typing import Any, Optional, Union

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from continuum_drake._scalar import all_finite
from continuum_drake.distributed.inbox import ChannelReader, DatagramInbox
from continuum_drake.distributed.lcmtypes import teleop_command_t, teleop_feedback_t
from continuum_drake.distributed.protocol import (
    ClockOffsetEstimator,
    MessageSpec,
    MessageVerifier,
    check_key,
    make_message,
)
from continuum_drake.network import LinkParams, packet_fate
from continuum_drake.validation import require_instance, require_int, require_positive


def wall_clock() -> float:
    """The clock of send times and delays: seconds since the Unix epoch (``time.time``). The
    two programs must share it: on one machine they do; across machines, synchronise the clocks
    (PTP or NTP) to well below the delays studied."""
    return time.time()


def offset_clock(offset: float) -> Callable[[], float]:
    """``wall_clock`` plus ``offset`` [s]: the clock of a machine whose clock is off by that
    much (the emulated skew of ``DistributedConfig.clock_offset``; ``wall_clock`` itself for
    0)."""
    offset = float(offset)
    if offset == 0.0:
        return wall_clock
    return lambda: time.time() + offset


def percentiles_ms(samples: Sequence[float], *quantiles: float) -> list[float]:
    """The ``quantiles`` (in [0, 100]) of ``samples`` [s] in ms (NaN for no samples)."""
    samples = np.asarray(samples, dtype=float)
    if samples.size == 0:
        return [math.nan for _ in quantiles]
    return [float(1e3 * np.percentile(samples, q)) for q in quantiles]


class MessageEncoder(LeafSystem):
    """Builds the message a program publishes.

    .. pydrake_system::

        name: MessageEncoder
        input_ports:
        - <field> (one per field of the MessageSpec)
        output_ports:
        - message

    ``message`` (abstract, ``spec.lcm_type``) carries the inputs, the protocol version,
    ``session_id``, this program's ``sender_id`` (random 63-bit, drawn at construction), the
    next sequence number (each evaluation takes one: connect ``message`` to one
    ``LcmPublisherSystem`` only), the send time on ``clock`` (a function returning seconds;
    ``wall_clock``), the echo of the newest message ``receiver`` (this program's
    ``MessageReceiver`` of the peer's messages; None: no echo) accepted, for the peer's clock
    offset estimate, and the MAC with ``key`` (None: zeros, unauthenticated). A non-finite input
    raises ValueError naming the port (the program's own signals: the simulation has failed).
    """

    def __init__(self, spec, session_id, key=None, clock=wall_clock, receiver=None):
        LeafSystem.__init__(self)
        require_instance("spec", spec, MessageSpec)
        require_int("session_id", session_id)
        if not callable(clock):
            raise ValueError(f"clock must be a function returning seconds, got {clock!r}")
        if receiver is not None:
            require_instance("receiver", receiver, MessageReceiver)
        self.spec, self.session_id, self.key = spec, int(session_id), check_key(key)
        self.clock, self.receiver = clock, receiver
        self.sender_id = secrets.randbits(63)
        self.sent = 0
        """Messages built so far (= sequence number of the last one)."""
        self._inputs = [
            (name, self.DeclareVectorInputPort(name, size)) for name, size in spec.fields
        ]
        self.DeclareAbstractOutputPort(
            "message", lambda: AbstractValue.Make(spec.lcm_type()), self._calc
        )

    def message(self, context: Context) -> Union[teleop_command_t, teleop_feedback_t]:
        """A new message from the inputs in ``context`` (this system's), with the next sequence
        number and the send time now (what ``message`` outputs; a program waiting for its peer
        publishes these itself)."""
        values = {}
        for name, port in self._inputs:
            value = port.Eval(context)
            if not all_finite(value):
                raise ValueError(f"MessageEncoder input port '{name}' is not finite: {value}")
            values[name] = value
        self.sent += 1
        echo = (0.0, 0.0) if self.receiver is None else self.receiver.echo
        return make_message(
            self.spec,
            values,
            self.session_id,
            self.sender_id,
            self.sent,
            self.clock(),
            self.key,
            echo,
        )

    def _calc(self, context, output):
        output.set_value(self.message(context))


class MessageReceiver(LeafSystem):
    """Receives one channel, checks every message and plays the emulated wide-area link.

    .. pydrake_system::

        name: MessageReceiver
        output_ports:
        - <field> (one per field of the MessageSpec)
        - age

    Subscribes to ``spec.channel`` on ``lcm`` (raw bytes: the checks of
    ``protocol.MessageVerifier`` run before anything is decoded into the diagram; Drake's
    ``LcmSubscriberSystem`` keeps only the newest decoded message, while the emulated link needs
    every message with its send time). On a udpm ``lcm`` a thread of its own reads the channel
    (``inbox.ChannelReader``) into its ``DatagramInbox``, stamping each datagram's arrival and
    keeping the peer's apart from the rest; on memq the receiver handles ``lcm``'s
    subscriptions at each update. Either way a program needs no other LCM system (Drake's
    ``LcmInterfaceSystem`` would poll at every simulator step, 2.5 kHz on the master, which
    cost more than the master's own work here), and a message waits at most one update period
    in the inbox.

    Every 1/``poll_rate`` s (discrete update): accepted messages enter the emulated link of
    ``link`` (``LinkParams``: delay, jitter, loss; the same per-packet draws as ``NetworkLink``,
    by sequence number, on top of the real transport), due at send time + delay + jitter on the
    wall clock; the newest due message is held (an older one arriving later is dropped). Outputs
    (held between updates): each field of the held message (``initial`` before the first), and
    ``age`` [s], wall-clock now minus the held message's send time (time since the receiver's
    first update before the first message). ``link.outages`` are not emulated here (stop a
    program instead). Times are on ``clock`` (``wall_clock``); a message whose send time leads
    it by more than ``max_lead`` [s] is rejected ("future").

    Every accepted message that echoes one of this program's (``MessageEncoder`` with this
    receiver) is a round trip of ``clock_offset`` (``ClockOffsetEstimator``: the peer's clock
    minus this one), so that a skew between the machines, which adds to the emulated delay one
    way and takes from it the other, is measured (``statistics``).
    """

    def __init__(
        self,
        spec,
        lcm,
        session_id,
        key=None,
        link=None,
        poll_rate=1000.0,
        initial=None,
        max_lead=0.5,
        clock=wall_clock,
    ):
        LeafSystem.__init__(self)
        require_instance("spec", spec, MessageSpec)
        link = LinkParams() if link is None else link
        require_instance("link", link, LinkParams)
        require_positive("poll_rate", poll_rate)
        if not callable(clock):
            raise ValueError(f"clock must be a function returning seconds, got {clock!r}")
        self.spec, self.link, self.poll_rate, self.clock = spec, link, float(poll_rate), clock
        self.verifier = MessageVerifier(
            spec,
            session_id,
            key,
            max_age=max(5.0, link.delay + link.jitter + 1.0),
            max_lead=max_lead,
            now=clock(),
            rate=link.rate,
        )
        self.clock_offset = ClockOffsetEstimator()
        """The peer's clock minus this program's, from the echoes of the accepted messages."""
        self.echo = (0.0, 0.0)
        """(send time, receive time) [s] of the newest accepted message: what this program's
        messages echo."""
        self.counts = self.verifier.counts
        sizes = [size for _, size in spec.fields]
        self._offsets = np.cumsum([0] + sizes)
        n = int(self._offsets[-1])

        def vector(values, what):
            values = {} if values is None else values
            unknown = set(values) - {name for name, _ in spec.fields}
            if unknown:
                raise ValueError(f"{what} has no field(s) {sorted(unknown)} of {spec.channel}")
            out = np.zeros(n)
            for (name, size), a, b in zip(spec.fields, self._offsets[:-1], self._offsets[1:]):
                if name in values:
                    out[a:b] = np.asarray(values[name], dtype=float).ravel()
            if not np.all(np.isfinite(out)):
                raise ValueError(f"{what} must be finite")
            return out

        self._initial = vector(initial, "initial")
        # Discrete state: [held fields (n), held send time, age]
        self.receiver_state = self.DeclareDiscreteState(
            BasicVector(np.concatenate([self._initial, [-math.inf, 0.0]]))
        )
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.poll_rate, 0.0, self._update)
        for (name, size), a, b in zip(spec.fields, self._offsets[:-1], self._offsets[1:]):
            self.DeclareVectorOutputPort(
                name,
                size,
                lambda context, output, a=a, b=b: output.SetFromVector(
                    context.get_discrete_state(self.receiver_state).get_value()[a:b]
                ),
                prerequisites_of_calc={self.xd_ticket()},
            )
        self.DeclareVectorOutputPort(
            "age",
            1,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self.receiver_state).get_value()[n + 1 : n + 2]
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self._n = n
        self._in_flight = []  # (due wall time, send time, values)
        self._started = None
        self.latencies = []
        """Transport latency of every accepted message [s]: receive time minus send time (the
        real network and this program's polling, before any emulated delay)."""
        self.emulated_losses = 0
        """Accepted messages the emulated link dropped (``link.loss``)."""
        self.inbox = DatagramInbox(self.verifier.from_peer, clock)
        """Where received datagrams wait, the peer's apart from the rest."""
        url = lcm.get_lcm_url() if hasattr(lcm, "get_lcm_url") else ""
        if url.startswith("udpm://"):
            self._reader, self._lcm = ChannelReader(url, spec.channel, self.inbox, self), None
        else:  # memq:// (in one process): Drake's instance delivers every message when handled
            self._reader, self._lcm = None, lcm
            lcm.Subscribe(channel=spec.channel, handler=self.inbox.put)

    MAX_PER_UPDATE = 256
    """Datagrams a receiver checks per update at most, the peer's first, so that no sender can
    stall the real-time loop: the rest wait in the inbox for the next update (at the master's
    1.25 kHz poll, 320 000 a second)."""

    def close(self) -> None:
        """Stop reading the network (the receive thread of a udpm channel; it also stops once
        this receiver is gone)."""
        if self._reader is not None:
            self._reader.close()

    def wait_for_datagram(self, timeout: float) -> None:
        """Block until a datagram has arrived on the channel (stamped with its arrival, it waits
        for ``accept_pending``) or ``timeout`` [s] has passed. A program waiting for its peer
        sleeps here."""
        if self._lcm is not None:
            self._lcm.HandleSubscriptions(max(0, int(1e3 * timeout)))
        else:
            self.inbox.wait(timeout)

    def accept_pending(self) -> int:
        """Check the datagrams received so far (at most ``MAX_PER_UPDATE``, the peer's first)
        and pass the accepted messages to the emulated link; returns how many were accepted.
        (The update does this; a program waiting for its peer calls it directly.)"""
        if self._lcm is not None:
            while self._lcm.HandleSubscriptions(0) and self.inbox.waiting < self.MAX_PER_UPDATE:
                pass
        taken = self.inbox.take(self.MAX_PER_UPDATE)
        if self.inbox.waiting:
            self.counts.flooded += 1  # more are waiting: the next update takes them
        accepted = 0
        for received, raw in taken:
            message = self.verifier.check(raw, received)
            if message is None:
                continue
            accepted += 1
            self.latencies.append(received - message.send_time)
            self.clock_offset.add(
                message.echo_send_time, message.echo_receive_time, message.send_time, received
            )
            if message.send_time > self.echo[0]:
                self.echo = (message.send_time, received)
            lost, jitter = packet_fate(self.link, message.sequence)
            if lost:
                self.emulated_losses += 1
                continue
            values = self.spec.values(message)
            self._in_flight.append(
                (
                    message.send_time + self.link.delay + jitter,
                    message.send_time,
                    np.concatenate([values[name] for name, _ in self.spec.fields]),
                )
            )
        return accepted

    def _update(self, context, discrete_state):
        now = self.clock()
        if self._started is None:
            self._started = now
        self.accept_pending()
        x = context.get_discrete_state(self.receiver_state).get_value()
        n = self._n
        held, sent = x[:n], x[n]
        due = [p for p in self._in_flight if p[0] <= now]
        if due:
            newest = max(due, key=lambda p: p[1])
            if newest[1] > sent:
                held, sent = newest[2], newest[1]
            self._in_flight = [p for p in self._in_flight if p[0] > now and p[1] > sent]
        age = now - (self._started if sent == -math.inf else sent)
        discrete_state.get_mutable_vector(self.receiver_state).SetFromVector(
            np.concatenate([held, [sent, age]])
        )

    def statistics(self) -> dict[str, Any]:
        """{messages_received, messages_accepted, messages_rejected, rejected_by_reason,
        messages_lost, messages_flooded, messages_shed_foreign, messages_shed_peer (datagrams
        the inbox shed), messages_dropped_by_emulation, peer_starts, transport_latency_p50_ms,
        transport_latency_p99_ms, transport_latency_max_ms,
        clock_offset_ms (the peer's clock minus this one), clock_offset_bound_ms (its +- bound),
        clock_offset_samples} so far (transport latencies include the clock offset)."""
        c = self.counts
        p50, p99, top = percentiles_ms(self.latencies, 50, 99, 100)
        return {
            "messages_received": c.received,
            "messages_accepted": c.accepted,
            "messages_rejected": c.rejected_total,
            "rejected_by_reason": dict(c.rejected),
            "messages_lost": c.lost,
            "messages_flooded": c.flooded,
            "messages_shed_foreign": self.inbox.shed_foreign,
            "messages_shed_peer": self.inbox.shed_peer,
            "messages_dropped_by_emulation": self.emulated_losses,
            "peer_starts": c.senders,
            "transport_latency_p50_ms": p50,
            "transport_latency_p99_ms": p99,
            "transport_latency_max_ms": top,
            "clock_offset_ms": 1e3 * self.clock_offset.offset,
            "clock_offset_bound_ms": 1e3 * self.clock_offset.bound,
            "clock_offset_samples": self.clock_offset.samples,
        }


class FeedbackWatchdog(LeafSystem):
    """The master's fail-safe without feedback: fades the displayed forces out and back in.

    .. pydrake_system::

        name: FeedbackWatchdog
        input_ports:
        - cable_forces
        - feedback_age
        output_ports:
        - cable_forces
        - watchdog

    Every 1/``rate`` s, the feedback is stale if ``feedback_age`` [s] is not finite or exceeds
    ``timeout`` [s]; a gain in [0, 1] then moves towards 0 (fresh: towards 1) by at most
    1/``fade_time`` per second. Outputs: ``cable_forces`` (size) = gain x input [N];
    ``watchdog`` (1): 1.0 while stale, else 0.0. So when the slave or the network goes away,
    what the operator feels ramps to zero in ``fade_time``, and when it returns, the forces
    re-engage no faster.
    """

    def __init__(self, size, timeout, rate, fade_time=0.5):
        LeafSystem.__init__(self)
        require_int("size", size, 1)
        require_positive("timeout", timeout)
        require_positive("rate", rate)
        require_positive("fade_time", fade_time)
        self.timeout, self.rate, self.fade_time = float(timeout), float(rate), float(fade_time)
        self._step = 1.0 / (self.rate * self.fade_time)
        self._forces = self.DeclareVectorInputPort("cable_forces", size)
        self._age = self.DeclareVectorInputPort("feedback_age", 1)
        self.watchdog_state = self.DeclareDiscreteState(BasicVector([1.0, 0.0]))
        """Discrete state: [gain, stale flag]; starts at full gain (the peer was found before the
        run)."""
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.rate, 0.0, self._update)
        self.DeclareVectorOutputPort("cable_forces", size, self._calc_forces)
        self.DeclareVectorOutputPort(
            "watchdog",
            1,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self.watchdog_state).get_value()[1:]
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _update(self, context, discrete_state):
        age = self._age.Eval(context)[0]
        stale = not (math.isfinite(age) and age <= self.timeout)
        gain = context.get_discrete_state(self.watchdog_state).get_value()[0]
        gain = max(gain - self._step, 0.0) if stale else min(gain + self._step, 1.0)
        discrete_state.get_mutable_vector(self.watchdog_state).SetFromVector(
            [gain, 1.0 if stale else 0.0]
        )

    def _calc_forces(self, context, output):
        output.SetFromVector(
            context.get_discrete_state(self.watchdog_state).get_value()[0]
            * self._forces.Eval(context)
        )


class SpinPacer(LeafSystem):
    """Paces an unpaced simulation (``target_realtime_rate`` 0) to the wall clock by spinning:
    at each tick t_k = k / ``rate`` [Hz] (a periodic publish event) it busy-waits until the wall
    clock reaches w_0 + t_k, w_0 the wall time of its first tick. A loop behind schedule runs
    on at once. Drake's own pacing sleeps between ticks instead; at 2.5 kHz each wake-up costs
    tens of microseconds and starts the tick with cold caches (docs/distributed.md). Add it
    before a ``TickMonitor``: publish events run in the order systems were added. It costs one
    core. No ports.

    While spinning it also sees when the CPU is taken from it: two clock reads in a row more
    than ``pause_threshold`` [s] apart (the kernel ran something else, or the hypervisor took
    the virtual CPU) are a pause (``pauses``, ``statistics``)."""

    def __init__(self, rate, pause_threshold=0.001):
        LeafSystem.__init__(self)
        require_positive("rate", rate)
        require_positive("pause_threshold", pause_threshold)
        self.rate, self.pause_threshold = float(rate), float(pause_threshold)
        self._origin = None
        self._pauses = []
        self.DeclarePeriodicPublishEvent(1.0 / self.rate, 0.0, self._tick)

    @property
    def origin(self) -> Optional[float]:
        """The wall time w_0 (``time.perf_counter`` [s]) that t = 0 stands for; None before the
        first tick."""
        return self._origin

    @property
    def pauses(self) -> np.ndarray:
        """(n, 2): the start (``time.perf_counter``) and length [s] of every pause so far."""
        return np.array(self._pauses, dtype=float).reshape(-1, 2)

    def statistics(self) -> dict[str, float]:
        """{spin_pauses, spin_paused_ms (their total), spin_pause_max_ms}."""
        lengths = self.pauses[:, 1]
        return {
            "spin_pauses": int(lengths.size),
            "spin_paused_ms": float(1e3 * lengths.sum()),
            "spin_pause_max_ms": float(1e3 * lengths.max()) if lengths.size else 0.0,
        }

    def _tick(self, context):
        t = context.get_time()
        now = time.perf_counter()
        if self._origin is None:
            self._origin = now - t
        deadline = self._origin + t
        while now < deadline:
            last, now = now, time.perf_counter()
            if now - last > self.pause_threshold:
                self._pauses.append((last, now - last))


class TickMonitor(LeafSystem):
    """Measures the lateness of a real-time loop at ``rate`` [Hz]. At each tick k (a periodic
    publish event at t_k = k / rate) it records the wall time w_k; a tick's lateness is
    (w_k - t_k) - min_j (w_j - t_j): how much later than the earliest-running tick it ran
    relative to its schedule (a paced simulator never runs ahead of the wall clock, so the
    earliest is on time). ``late_threshold`` [s]: a tick later than this counts as late. No
    ports."""

    def __init__(self, rate, late_threshold=0.002):
        LeafSystem.__init__(self)
        require_positive("rate", rate)
        require_positive("late_threshold", late_threshold)
        self.rate, self.late_threshold = float(rate), float(late_threshold)
        self._offsets = np.zeros(1 << 16)
        self._count = 0
        self.DeclarePeriodicPublishEvent(1.0 / self.rate, 0.0, self._tick)

    def _tick(self, context):
        if self._count == self._offsets.size:
            self._offsets = np.concatenate([self._offsets, np.zeros_like(self._offsets)])
        self._offsets[self._count] = time.perf_counter() - context.get_time()
        self._count += 1

    @property
    def offsets(self) -> np.ndarray:
        """w_k - t_k of every tick so far [s] (``time.perf_counter`` minus simulated time)."""
        return self._offsets[: self._count]

    @property
    def lateness(self) -> np.ndarray:
        """Lateness of every tick so far [s]."""
        offsets = self.offsets
        return offsets - offsets.min() if offsets.size else offsets

    def statistics(self) -> dict[str, float]:
        """{ticks, late_ticks, late_tick_fraction, tick_lateness_p50_ms, _p99_ms, _max_ms}."""
        lateness = self.lateness
        late = int((lateness > self.late_threshold).sum())
        p50, p99, top = percentiles_ms(lateness, 50, 99, 100)
        return {
            "ticks": int(self._count),
            "late_ticks": late,
            "late_tick_fraction": late / self._count if self._count else math.nan,
            "tick_lateness_p50_ms": p50,
            "tick_lateness_p99_ms": p99,
            "tick_lateness_max_ms": top,
        }
