"""Links between master and slave (the T_delay block of Fig. 2.7).

``NetworkLink`` samples its input at the link rate (26 Hz, the serial link of 2.2.5) and
delivers each sample after a one-way delay, with optional seeded jitter, packet loss and
outages; the receiver holds the newest sample delivered so far and reports its age.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, numeric_value, values

DEFAULT_LINK_RATE = 26.0
"""Packets per second of the HaptOct's serial link (2.2.5) [Hz]."""


@dataclass(frozen=True)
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
    outages: tuple = ()
    """((start, end), ...) [s]: packets sent in these windows are lost."""
    seed: int = 0
    """Seed of the jitter and loss draws (a packet's draws depend only on seed and index)."""

    def __post_init__(self):
        for name, value, ok, accepted in (
            ("rate", self.rate, lambda x: x > 0, "> 0"),
            ("delay", self.delay, lambda x: x >= 0, ">= 0"),
            ("jitter", self.jitter, lambda x: x >= 0, ">= 0"),
            ("loss", self.loss, lambda x: 0 <= x < 1, "in [0, 1)"),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok(value)):
                raise ValueError(f"{name} must be {accepted}, got {value!r}")
        for window in self.outages:
            if len(window) != 2 or not window[0] < window[1]:
                raise ValueError(f"outages must be (start, end) pairs with start < end, got {window!r}")

    @property
    def period(self):
        return 1.0 / self.rate


@dataclass
class _LinkQueue:
    """Packets in flight: (delivery_time, send_time, value), plus the newest delivered one."""

    held: tuple = (-math.inf, -math.inf, None)
    in_flight: list = field(default_factory=list)


@TemplateSystem.define("NetworkLink_", T_list=SYSTEM_SCALARS)
def NetworkLink_(T):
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
            self.initial = np.zeros(self.size) if initial is None else np.asarray(initial, dtype=float)
            if self.initial.shape != (self.size,) or not np.all(np.isfinite(self.initial)):
                raise ValueError(f"initial must be a finite vector of size {size}")
            self._input = self.DeclareVectorInputPort("input", self.size)
            self._queue = self.DeclareAbstractState(
                AbstractValue.Make(_LinkQueue(held=(-math.inf, -math.inf, self.initial))))
            self.DeclarePeriodicUnrestrictedUpdateEvent(params.period, 0.0, self._sample)
            self.DeclareVectorOutputPort("output", self.size, self._calc_output,
                                         prerequisites_of_calc={self.all_state_ticket(), self.time_ticket()})
            self.DeclareVectorOutputPort("age", 1, self._calc_age,
                                         prerequisites_of_calc={self.all_state_ticket(), self.time_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.size, other.params, other.initial, converter=converter)

        def packet_fate(self, index):
            """(lost, jitter [s]) of packet ``index`` (deterministic in seed and index)."""
            p = self.params
            if p.jitter == 0 and p.loss == 0:
                return False, 0.0
            rng = np.random.default_rng([p.seed, index])
            lost_draw, jitter_draw = rng.random(2)
            return bool(lost_draw < p.loss), p.jitter * jitter_draw

        def _newest(self, queue, t):
            """The newest packet delivered by time t (held one if none newer has arrived)."""
            held = queue.held
            for packet in queue.in_flight:
                if packet[0] <= t and packet[1] > held[1]:
                    held = packet
            return held

        def _sample(self, context, state):
            t = numeric_value(context.get_time())
            queue = context.get_abstract_state(0).get_value()
            held = self._newest(queue, t)
            in_flight = [p for p in queue.in_flight if p[0] > t and p[1] > held[1]]
            index = int(round(t * self.params.rate))
            lost, jitter = self.packet_fate(index)
            lost = lost or any(a <= t < b for a, b in self.params.outages)
            if not lost:
                value = np.array(self._input.Eval(context))
                if not all_finite(value):
                    raise ValueError(f"NetworkLink input port 'input' is not finite at t = {t}: {values(value)}")
                in_flight.append((t + self.params.delay + jitter, t, value))
            state.get_mutable_abstract_state(0).set_value(_LinkQueue(held=held, in_flight=in_flight))

        def _calc_output(self, context, output):
            output.SetFromVector(self._newest(context.get_abstract_state(0).get_value(),
                                              numeric_value(context.get_time()))[2])

        def _calc_age(self, context, output):
            t = numeric_value(context.get_time())
            sent = self._newest(context.get_abstract_state(0).get_value(), t)[1]
            output.SetFromVector([t if sent == -math.inf else t - sent])

    return Impl


NetworkLink = NetworkLink_[None]


@dataclass(frozen=True)
class WaveParams:
    """A wave-variable channel (Niemeyer and Slotine 1991, 2004) per cable."""

    b: float = 20.0
    """Wave impedance [N s/m] per cable, matched to the slave side (its coupling C times the
    slave's tracking time constant, about 450 N/m x 0.05 s): felt free-space mass about b T,
    contact stiffness about b / T (T the one-way delay)."""
    drift_gain: float = 0.5
    """Position-drift correction [1/s]: the slave's command relaxes towards the master's
    (transmitted) cable lengths at this rate."""
    passivity_control: bool = True
    """Hannaford-Ryu time-domain passivity controller on the master port."""

    def __post_init__(self):
        for name in ("b", "drift_gain"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0) or (name == "b" and value == 0):
                raise ValueError(f"{name} must be {'> 0' if name == 'b' else '>= 0'}, got {value!r}")


def _window_mean(context, integral_group, mark_group):
    """Mean of a wave over the updates since the last link sample, from its running integral
    (the group holds [integral of the wave, integrated time])."""
    integral = context.get_discrete_state(integral_group).get_value()
    mark = context.get_discrete_state(mark_group).get_value()
    n = integral.size - 1
    elapsed = integral[n] - mark[n]
    return (integral[:n] - mark[:n]) / elapsed if elapsed > 0 else np.zeros(n)


class WaveMaster(LeafSystem):
    """Master end of a wave channel with a passivity observer and controller.

    .. pydrake_system::

        name: WaveMaster
        input_ports:
        - master_velocity
        - master_position
        - wave_in
        output_ports:
        - wave_out
        - master_force
        - observed_energy

    Per cable (velocity xdot [m/s] of the master cable, received wave v), every 1/rate s:
    F = b xdot - sqrt(2b) v, u = (b xdot + F) / sqrt(2b) = sqrt(2b) xdot - v. What is sent at
    each link sample is the mean of u over the link period just ended (``wave_out`` =
    [mean u, x_master]): by Cauchy-Schwarz a held mean carries no more energy than the wave it
    replaces, so sampling does not break the channel's passivity for a constant delay.
    The observer accumulates E += dT F_applied . xdot (the energy the operator has put into
    the channel; F_applied after the pretension and the [0, force_limit] a cable allows);
    with the controller on, when E would turn negative it adds the damping
    alpha = -E / (dT |xdot|^2) that restores it (Hannaford and Ryu 2002), which also covers
    jitter and loss. ``master_force`` is pretension + F_applied [N], ``observed_energy`` E [J].
    """

    def __init__(self, size, params=WaveParams(), rate=2500.0, pretension=3.0, force_limit=8.0,
                 link_rate=DEFAULT_LINK_RATE):
        super().__init__()
        self.size, self.params = int(size), params
        self.dt = 1.0 / rate
        self.pretension, self.force_limit = float(pretension), float(force_limit)
        if not 0 <= pretension < force_limit:
            raise ValueError("pretension must be in [0, force_limit)")
        n = self.size
        self._xdot = self.DeclareVectorInputPort("master_velocity", n)
        self._x = self.DeclareVectorInputPort("master_position", n)
        self._v = self.DeclareVectorInputPort("wave_in", n)
        forces = self.DeclareDiscreteState(np.full(n, self.pretension))
        energy = self.DeclareDiscreteState(np.zeros(1))
        self.DeclareDiscreteState(np.zeros(n + 1))  # 2: running integral of u, integrated time
        self.DeclareDiscreteState(np.zeros(n + 1))  # 3: group 2 at the last link sample
        self.DeclareDiscreteState(np.zeros(n))  # 4: mean u of the last completed link period
        self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / link_rate, 0.0, self._close_window)
        self.DeclareVectorOutputPort("wave_out", BasicVector(2 * n), self._calc_wave,
                                     prerequisites_of_calc={self.xd_ticket(), self._x.ticket()})
        self.DeclareStateOutputPort("master_force", forces)
        self.DeclareStateOutputPort("observed_energy", energy)

    def _calc_wave(self, context, output):
        output.SetFromVector(np.concatenate([context.get_discrete_state(4).get_value(), self._x.Eval(context)]))

    def _close_window(self, context, discrete_state):
        discrete_state.get_mutable_vector(4).SetFromVector(_window_mean(context, 2, 3))
        discrete_state.get_mutable_vector(3).SetFromVector(context.get_discrete_state(2).get_value())

    def _update(self, context, discrete_state):
        b = self.params.b
        xdot, v = self._xdot.Eval(context), self._v.Eval(context)
        if not math.isfinite(xdot.sum() + v.sum()):
            raise ValueError("WaveMaster input 'master_velocity' or 'wave_in' is not finite")
        F = b * xdot - math.sqrt(2 * b) * v
        applied = np.clip(self.pretension + F, 0.0, self.force_limit) - self.pretension
        energy = context.get_discrete_state(1).get_value()[0] + self.dt * float(applied @ xdot)
        speed2 = float(xdot @ xdot)
        if self.params.passivity_control and energy < 0 and speed2 > 1e-12:
            alpha = -energy / (self.dt * speed2)
            damped = np.clip(self.pretension + applied + alpha * xdot, 0.0, self.force_limit) - self.pretension
            energy += self.dt * float((damped - applied) @ xdot)
            applied = damped
        u = math.sqrt(2 * b) * xdot - v
        discrete_state.get_mutable_vector(0).SetFromVector(self.pretension + applied)
        discrete_state.get_mutable_vector(1).SetFromVector([energy])
        discrete_state.get_mutable_vector(2).SetFromVector(
            context.get_discrete_state(2).get_value() + self.dt * np.append(u, 1.0))


class WaveSlave(LeafSystem):
    """Slave end of a wave channel: wave in, position command out, matched coupling.

    .. pydrake_system::

        name: WaveSlave
        input_ports:
        - wave_in
        - slave_position
        output_ports:
        - wave_out
        - command

    ``wave_in`` = [u, x_master] from the link; ``slave_position`` x_s, the slave's cable
    lengths in master units [m]. Every 1/rate s the command x_d is coupled to the slave by
    F_s = C (x_d - x_s) [N] (C = ``coupling``) and moves with the wave velocity
    xdot_d = (sqrt(2b) u - F_s) / b, integrated implicitly (stable for any C dt / b), plus the
    drift correction drift_gain (x_master - x_d). The returning wave v = u - sqrt(2 / b) F_s is
    sent as its mean over each link period (``wave_out``); ``command`` x_d [m].
    """

    def __init__(self, size, initial_command, params=WaveParams(), rate=2500.0, coupling=450.0,
                 link_rate=DEFAULT_LINK_RATE):
        super().__init__()
        self.size, self.params = int(size), params
        self.dt = 1.0 / rate
        if not coupling > 0:
            raise ValueError(f"coupling must be > 0 N/m, got {coupling}")
        self.coupling = float(coupling)
        n = self.size
        self._u = self.DeclareVectorInputPort("wave_in", 2 * n)
        self._xs = self.DeclareVectorInputPort("slave_position", n)
        command = self.DeclareDiscreteState(np.asarray(initial_command, dtype=float))
        self.DeclareDiscreteState(np.zeros(n + 1))  # 1: running integral of v, integrated time
        self.DeclareDiscreteState(np.zeros(n + 1))  # 2: group 1 at the last link sample
        mean = self.DeclareDiscreteState(np.zeros(n))  # 3: mean v of the last completed period
        self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / link_rate, 0.0, self._close_window)
        self.DeclareStateOutputPort("wave_out", mean)
        self.DeclareStateOutputPort("command", command)

    def _close_window(self, context, discrete_state):
        discrete_state.get_mutable_vector(3).SetFromVector(_window_mean(context, 1, 2))
        discrete_state.get_mutable_vector(2).SetFromVector(context.get_discrete_state(1).get_value())

    def _update(self, context, discrete_state):
        b, C, dt = self.params.b, self.coupling, self.dt
        packet, x_s = self._u.Eval(context), self._xs.Eval(context)
        if not math.isfinite(packet.sum() + x_s.sum()):
            raise ValueError("WaveSlave input 'wave_in' or 'slave_position' is not finite")
        u, x_master = packet[: self.size], packet[self.size:]
        x_d = context.get_discrete_state(0).get_value()
        drift = self.params.drift_gain * (x_master - x_d)
        x_new = (x_d + dt * ((math.sqrt(2 * b) * u + C * x_s) / b + drift)) / (1.0 + dt * C / b)
        v = u - math.sqrt(2.0 / b) * C * (x_new - x_s)
        discrete_state.get_mutable_vector(0).SetFromVector(x_new)
        discrete_state.get_mutable_vector(1).SetFromVector(context.get_discrete_state(1).get_value() + dt * np.append(v, 1.0))


class PassivityObserver(LeafSystem):
    """Time-domain passivity observer of a one-port (Hannaford and Ryu 2002).

    .. pydrake_system::

        name: PassivityObserver
        input_ports:
        - force
        - velocity
        output_ports:
        - observed_energy

    Every 1/rate s: E += dT force . velocity [J], the energy that has flowed into the port
    (force [N] and velocity [m/s] per channel, same sign convention). A passive port keeps
    E >= -E(0). ``WaveMaster`` runs the same observer with its controller on the master port;
    this one watches any port, e.g. the direct scheme's cables.
    """

    def __init__(self, size, rate=2500.0):
        super().__init__()
        self.dt = 1.0 / rate
        self._force = self.DeclareVectorInputPort("force", size)
        self._velocity = self.DeclareVectorInputPort("velocity", size)
        energy = self.DeclareDiscreteState(np.zeros(1))
        self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._update)
        self.DeclareStateOutputPort("observed_energy", energy)

    def _update(self, context, discrete_state):
        power = float(self._force.Eval(context) @ self._velocity.Eval(context))
        if not math.isfinite(power):
            raise ValueError("PassivityObserver inputs 'force' and 'velocity' must be finite")
        discrete_state.get_mutable_vector(0).SetFromVector(context.get_discrete_state(0).get_value() + self.dt * power)


def WaveVariableLink(size, params=WaveParams(), master_to_slave=LinkParams(), slave_to_master=LinkParams(seed=1),
                     initial_master_position=None, haptic_rate=2500.0, pretension=3.0, force_limit=8.0,
                     coupling=450.0):
    """The wave-variable channel as one Diagram: WaveMaster -> NetworkLink -> WaveSlave ->
    NetworkLink -> WaveMaster (Niemeyer and Slotine; Anderson and Spong's scattering).

    Exported inputs ``master_velocity``, ``master_position`` (cable rates [m/s] and lengths
    [m] of the master), ``slave_position`` (the slave's cable lengths in master units [m]);
    outputs ``master_force`` (cable forces [N]), ``observed_energy`` [J], ``command`` (the
    slave's cable-length command [m]) and ``command_age`` [s].
    """
    from pydrake.systems.framework import DiagramBuilder

    x0 = np.zeros(size) if initial_master_position is None else np.asarray(initial_master_position, dtype=float)
    builder = DiagramBuilder()
    master = builder.AddNamedSystem("wave_master", WaveMaster(size, params, haptic_rate, pretension, force_limit,
                                                             link_rate=master_to_slave.rate))
    forward = builder.AddNamedSystem("link_master_to_slave", NetworkLink(2 * size, master_to_slave,
                                                                         initial=np.concatenate([np.zeros(size), x0])))
    back = builder.AddNamedSystem("link_slave_to_master", NetworkLink(size, slave_to_master))
    slave = builder.AddNamedSystem("wave_slave", WaveSlave(size, x0, params, haptic_rate, coupling,
                                                           link_rate=slave_to_master.rate))
    builder.Connect(master.GetOutputPort("wave_out"), forward.GetInputPort("input"))
    builder.Connect(forward.GetOutputPort("output"), slave.GetInputPort("wave_in"))
    builder.Connect(slave.GetOutputPort("wave_out"), back.GetInputPort("input"))
    builder.Connect(back.GetOutputPort("output"), master.GetInputPort("wave_in"))
    builder.ExportInput(master.GetInputPort("master_velocity"), "master_velocity")
    builder.ExportInput(master.GetInputPort("master_position"), "master_position")
    builder.ExportInput(slave.GetInputPort("slave_position"), "slave_position")
    builder.ExportOutput(master.GetOutputPort("master_force"), "master_force")
    builder.ExportOutput(master.GetOutputPort("observed_energy"), "observed_energy")
    builder.ExportOutput(slave.GetOutputPort("command"), "command")
    builder.ExportOutput(forward.GetOutputPort("age"), "command_age")
    diagram = builder.Build()
    diagram.set_name("wave_variable_link")
    return diagram
