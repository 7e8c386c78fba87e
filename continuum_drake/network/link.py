"""Links between master and slave (the T_delay block of Fig. 2.7).

``NetworkLink`` samples its input at the link rate (26 Hz, the serial link of 2.2.5) and
delivers each sample after a one-way delay, with optional seeded jitter, packet loss and
outages; the receiver holds the newest sample delivered so far and reports its age.
"""

import math
import sys
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, numeric_value, values
from continuum_drake.validation import (
    RATE_RANGE,
    require,
    require_fields,
    require_int,
    require_vector,
)

DEFAULT_LINK_RATE = 26.0
"""Packets per second of the HaptOct's serial link (2.2.5) [Hz]."""


@dataclass
class LinkParams:
    """A one-way link."""

    rate: float = DEFAULT_LINK_RATE
    """Sampling (packet) rate [Hz], > 0."""
    delay: float = 0.0
    """Constant one-way delay [s], >= 0 (0.1 s: the Houston-Clemson case of 2.4)."""
    jitter: float = 0.0
    """Extra delay per packet, uniform in [0, jitter] [s], >= 0."""
    loss: float = 0.0
    """Probability that a packet is lost, in [0, 1)."""
    outages: list[list[float]] = field(default_factory=list)
    """((start, end), ...) [s]: packets sent in these windows are lost (finite, start < end)."""
    seed: int = 0
    """Seed of the jitter and loss draws, an integer >= 0 (a packet's draws depend only on seed
    and index)."""

    def __post_init__(self):
        # Numbers are Python or numpy reals (np.float32 too), never bools or strings.
        for name, value, ok, accepted in (
            (
                "rate",
                self.rate,
                lambda x: RATE_RANGE[0] <= x <= RATE_RANGE[1],
                f"a rate in [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] Hz",
            ),
            ("delay", self.delay, lambda x: x >= 0, "a finite number >= 0 [s]"),
            ("jitter", self.jitter, lambda x: x >= 0, "a finite number >= 0 [s]"),
            ("loss", self.loss, lambda x: 0 <= x < 1, "a probability in [0, 1)"),
        ):
            require(name, value, ok, accepted)
        require_int("seed", self.seed, 0)
        require_fields(self, skip=("outages",))
        if isinstance(self.outages, (str, bytes, dict)) or not hasattr(self.outages, "__iter__"):
            raise ValueError(
                f"outages must be a list of (start, end) pairs [s], got {self.outages!r:.100}"
            )
        for i, window in enumerate(self.outages):
            start, end = require_vector(
                f"outages[{i}]", window, 2, accepted="(start, end) finite times [s]"
            )
            if not start < end:
                raise ValueError(
                    f"outages must be (start, end) pairs with start < end, got outages[{i}] = "
                    f"{window!r}"
                )

    @property
    def period(self) -> float:
        """Time between packets [s]."""
        return 1.0 / self.rate

    def watchdog_timeout(self, margin: float) -> float:
        """The age [s] beyond which a packet of this link is stale for a receiver's watchdog: the
        delay plus the jitter (the oldest a packet arrives) plus ``margin`` [s]."""
        return self.delay + self.jitter + margin

    def check_watchdog_margin(self, margin: float, owner: str) -> None:
        """Refuse a watchdog ``margin`` [s] (the field ``{owner}.watchdog_margin``) that this link
        cannot meet: between two packets a command ages by one period, so a margin of one period
        or less would trip the watchdog between packets that arrive on time."""
        require(f"{owner}.watchdog_margin", margin, lambda x: x > 0, "a finite number > 0 [s]")
        if not margin > self.period:
            raise ValueError(
                f"{owner}.watchdog_margin ({margin:g} s) must exceed the link's packet period "
                f"({self.period:g} s at rate {self.rate:g} Hz): the watchdog would trip between "
                "packets that arrive on time"
            )


def packet_fate(params: LinkParams, index: int) -> tuple[bool, float]:
    """(lost, jitter [s]) of packet ``index`` (an integer >= 0) on a link of ``LinkParams``:
    deterministic in ``params.seed`` and ``index``, so a run repeats and the distributed
    programs emulate the same link as ``NetworkLink``."""
    if params.jitter == 0 and params.loss == 0:
        return False, 0.0
    lost_draw, jitter_draw = np.random.default_rng([params.seed, index]).random(2)
    return bool(lost_draw < params.loss), params.jitter * jitter_draw


@dataclass
class _LinkQueue:
    """Packets in flight: (delivery_time, send_time, value), plus the newest delivered one."""

    held: tuple = (-math.inf, -math.inf, None)
    in_flight: list = field(default_factory=list)


@TemplateSystem.define("NetworkLink_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def NetworkLink_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """Sampled one-way link with delay, jitter, loss and outages.

        .. pydrake_system::

            name: NetworkLink
            input_ports:
            - input
            output_ports:
            - output
            - age

        ``input`` (size) is sampled every 1/rate s (first sample at t = 0); sample k is sent at
        t_k and delivered at t_k + delay + jitter_k unless lost. ``output`` holds the newest
        delivered sample (a packet older than the one held is discarded on arrival); until the
        first delivery it holds ``initial``. ``age`` [s] is t minus the send time of what is
        held (t itself before the first delivery). The packets in flight are abstract state
        (a list), which keeps the scalar type of their values (float or AutoDiffXd).
        """

        def _construct(self, size, params=LinkParams(), initial=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if int(size) != size or size < 1:
                raise ValueError(f"size must be a positive integer, got {size}")
            if not isinstance(params, LinkParams):
                raise ValueError("params must be a LinkParams")
            self.size = int(size)
            self.params = params
            self.initial = (
                np.zeros(self.size) if initial is None else np.asarray(initial, dtype=float)
            )
            if self.initial.shape != (self.size,) or not np.all(np.isfinite(self.initial)):
                raise ValueError(f"initial must be a finite vector of size {size}")
            self._input = self.DeclareVectorInputPort("input", self.size)
            self.queue_state = self.DeclareAbstractState(
                AbstractValue.Make(_LinkQueue(held=(-math.inf, -math.inf, self.initial)))
            )
            """Abstract-state group: the packet held and the packets in flight."""
            self.DeclarePeriodicUnrestrictedUpdateEvent(params.period, 0.0, self._sample)
            self.DeclareVectorOutputPort(
                "output",
                self.size,
                self._calc_output,
                prerequisites_of_calc={self.all_state_ticket(), self.time_ticket()},
            )
            self.DeclareVectorOutputPort(
                "age",
                1,
                self._calc_age,
                prerequisites_of_calc={self.all_state_ticket(), self.time_ticket()},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.size, other.params, other.initial, converter=converter)

        def packet_fate(self, index: int) -> tuple[bool, float]:
            """(lost, jitter [s]) of packet ``index`` (``packet_fate``)."""
            return packet_fate(self.params, index)

        def _newest(self, queue, t):
            """The newest packet delivered by time t (held one if none newer has arrived)."""
            held = queue.held
            for packet in queue.in_flight:
                if packet[0] <= t and packet[1] > held[1]:
                    held = packet
            return held

        def _sample(self, context, state):
            t = numeric_value(context.get_time())
            queue = context.get_abstract_state(self.queue_state).get_value()
            held = self._newest(queue, t)
            in_flight = [p for p in queue.in_flight if p[0] > t and p[1] > held[1]]
            index = int(round(t * self.params.rate))
            lost, jitter = self.packet_fate(index)
            lost = lost or any(a <= t < b for a, b in self.params.outages)
            if not lost:
                value = np.array(self._input.Eval(context))
                if not all_finite(value):
                    raise ValueError(
                        f"NetworkLink input port 'input' is not finite at t = {t}: {values(value)}"
                    )
                in_flight.append((t + self.params.delay + jitter, t, value))
            state.get_mutable_abstract_state(self.queue_state).set_value(
                _LinkQueue(held=held, in_flight=in_flight)
            )

        def _calc_output(self, context, output):
            output.SetFromVector(
                self._newest(
                    context.get_abstract_state(self.queue_state).get_value(),
                    numeric_value(context.get_time()),
                )[2]
            )

        def _calc_age(self, context, output):
            t = numeric_value(context.get_time())
            sent = self._newest(context.get_abstract_state(self.queue_state).get_value(), t)[1]
            output.SetFromVector([t if sent == -math.inf else t - sent])

    return Impl


NetworkLink = NetworkLink_[None]
