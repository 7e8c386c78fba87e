"""The wave-variable channel (Niemeyer and Slotine 1991, 2004) with a Hannaford-Ryu passivity
observer and controller: ``WaveMaster``, ``WaveSlave`` and ``WaveVariableLink`` (both ends joined
by two ``NetworkLink``s)."""

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.systems.framework import BasicVector_, Diagram, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, all_finite, values
from continuum_drake.errors import system_error
from continuum_drake.network.link import DEFAULT_LINK_RATE, LinkParams, NetworkLink
from continuum_drake.params import HAPTIC_RATE
from continuum_drake.validation import require_fields, require_nonnegative, require_positive


@dataclass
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
        require_fields(self)
        require_positive("b", self.b)
        require_nonnegative("drift_gain", self.drift_gain)


def _window_mean(context, integral_state, mark_state):
    """Mean of a wave over the updates since the last link sample, from its running integral
    (the discrete-state group ``integral_state`` holds [integral of the wave, integrated time];
    ``mark_state`` its value at the last link sample)."""
    integral = context.get_discrete_state(integral_state).CopyToVector()
    mark = context.get_discrete_state(mark_state).CopyToVector()
    n = integral.size - 1
    elapsed = integral[n] - mark[n]
    return (integral[:n] - mark[:n]) / elapsed if elapsed > 0 else np.zeros(n)


@TemplateSystem.define("WaveMaster_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def WaveMaster_(T: type) -> type:
    class Impl(LeafSystem_[T]):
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

        def _construct(
            self,
            size,
            params=WaveParams(),
            rate=HAPTIC_RATE,
            pretension=3.0,
            force_limit=8.0,
            link_rate=DEFAULT_LINK_RATE,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            self._copy_arguments = dict(
                size=size,
                params=params,
                rate=rate,
                pretension=pretension,
                force_limit=force_limit,
                link_rate=link_rate,
            )
            self.size, self.params = int(size), params
            self.dt = 1.0 / rate
            self.pretension, self.force_limit = float(pretension), float(force_limit)
            if not 0 <= pretension < force_limit:
                raise ValueError("pretension must be in [0, force_limit)")
            n = self.size
            self._xdot = self.DeclareVectorInputPort("master_velocity", n)
            self._x = self.DeclareVectorInputPort("master_position", n)
            self._v = self.DeclareVectorInputPort("wave_in", n)
            self.forces_state = self.DeclareDiscreteState(np.full(n, self.pretension))
            """Discrete-state group: the cable forces pretension + F_applied [N]
            (``master_force``)."""
            self.energy_state = self.DeclareDiscreteState(np.zeros(1))
            """Discrete-state group: the observed energy E [J] (``observed_energy``)."""
            self.integral_state = self.DeclareDiscreteState(np.zeros(n + 1))
            """Discrete-state group: [running integral of u, integrated time]."""
            self.mark_state = self.DeclareDiscreteState(np.zeros(n + 1))
            """Discrete-state group: ``integral_state`` at the last link sample."""
            self.mean_state = self.DeclareDiscreteState(np.zeros(n))
            """Discrete-state group: mean u of the last completed link period (sent on
            ``wave_out``)."""
            self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._update)
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / link_rate, 0.0, self._close_window)
            self.DeclareVectorOutputPort(
                "wave_out",
                BasicVector_[T](2 * n),
                self._calc_wave,
                prerequisites_of_calc={self.xd_ticket(), self._x.ticket()},
            )
            self.DeclareStateOutputPort("master_force", self.forces_state)
            self.DeclareStateOutputPort("observed_energy", self.energy_state)

        def _calc_wave(self, context, output):
            x = self._x.Eval(context)
            if not all_finite(x):
                raise system_error(
                    self, "input port 'master_position' is not finite", context, str(values(x))
                )
            output.SetFromVector(
                np.concatenate([context.get_discrete_state(self.mean_state).CopyToVector(), x])
            )

        def _close_window(self, context, discrete_state):
            discrete_state.get_mutable_vector(self.mean_state).SetFromVector(
                _window_mean(context, self.integral_state, self.mark_state)
            )
            discrete_state.get_mutable_vector(self.mark_state).SetFromVector(
                context.get_discrete_state(self.integral_state).CopyToVector()
            )

        def _update(self, context, discrete_state):
            b = self.params.b
            xdot, v = self._xdot.Eval(context), self._v.Eval(context)
            for name, value in (("master_velocity", xdot), ("wave_in", v)):
                if not all_finite(value):
                    raise system_error(
                        self, f"input port '{name}' is not finite", context, str(values(value))
                    )
            F = b * xdot - math.sqrt(2 * b) * v
            applied = np.clip(self.pretension + F, 0.0, self.force_limit) - self.pretension
            energy = context.get_discrete_state(self.energy_state).CopyToVector()[0] + self.dt * (
                applied @ xdot
            )
            speed2 = xdot @ xdot
            if self.params.passivity_control and energy < 0 and speed2 > 1e-12:
                alpha = -energy / (self.dt * speed2)
                damped = (
                    np.clip(self.pretension + applied + alpha * xdot, 0.0, self.force_limit)
                    - self.pretension
                )
                energy = energy + self.dt * ((damped - applied) @ xdot)
                applied = damped
            u = math.sqrt(2 * b) * xdot - v
            discrete_state.get_mutable_vector(self.forces_state).SetFromVector(
                self.pretension + applied
            )
            discrete_state.get_mutable_vector(self.energy_state).SetFromVector([energy])
            discrete_state.get_mutable_vector(self.integral_state).SetFromVector(
                context.get_discrete_state(self.integral_state).CopyToVector()
                + self.dt * np.append(u, 1.0)
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, **other._copy_arguments, converter=converter)

    return Impl


WaveMaster = WaveMaster_[None]


@TemplateSystem.define("WaveSlave_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def WaveSlave_(T: type) -> type:
    class Impl(LeafSystem_[T]):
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

        def _construct(
            self,
            size,
            initial_command,
            params=WaveParams(),
            rate=HAPTIC_RATE,
            coupling=450.0,
            link_rate=DEFAULT_LINK_RATE,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            self._copy_arguments = dict(
                size=size,
                initial_command=initial_command,
                params=params,
                rate=rate,
                coupling=coupling,
                link_rate=link_rate,
            )
            self.size, self.params = int(size), params
            self.dt = 1.0 / rate
            if not coupling > 0:
                raise ValueError(f"coupling must be > 0 N/m, got {coupling}")
            self.coupling = float(coupling)
            n = self.size
            self._u = self.DeclareVectorInputPort("wave_in", 2 * n)
            self._xs = self.DeclareVectorInputPort("slave_position", n)
            self.command_state = self.DeclareDiscreteState(np.asarray(initial_command, dtype=float))
            """Discrete-state group: the command x_d [m] (``command``)."""
            self.integral_state = self.DeclareDiscreteState(np.zeros(n + 1))
            """Discrete-state group: [running integral of v, integrated time]."""
            self.mark_state = self.DeclareDiscreteState(np.zeros(n + 1))
            """Discrete-state group: ``integral_state`` at the last link sample."""
            self.mean_state = self.DeclareDiscreteState(np.zeros(n))
            """Discrete-state group: mean v of the last completed link period (``wave_out``)."""
            self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._update)
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / link_rate, 0.0, self._close_window)
            self.DeclareStateOutputPort("wave_out", self.mean_state)
            self.DeclareStateOutputPort("command", self.command_state)

        def _close_window(self, context, discrete_state):
            discrete_state.get_mutable_vector(self.mean_state).SetFromVector(
                _window_mean(context, self.integral_state, self.mark_state)
            )
            discrete_state.get_mutable_vector(self.mark_state).SetFromVector(
                context.get_discrete_state(self.integral_state).CopyToVector()
            )

        def _update(self, context, discrete_state):
            b, C, dt = self.params.b, self.coupling, self.dt
            packet, x_s = self._u.Eval(context), self._xs.Eval(context)
            for name, value in (("wave_in", packet), ("slave_position", x_s)):
                if not all_finite(value):
                    raise system_error(
                        self, f"input port '{name}' is not finite", context, str(values(value))
                    )
            u, x_master = packet[: self.size], packet[self.size :]
            x_d = context.get_discrete_state(self.command_state).CopyToVector()
            drift = self.params.drift_gain * (x_master - x_d)
            x_new = (x_d + dt * ((math.sqrt(2 * b) * u + C * x_s) / b + drift)) / (1.0 + dt * C / b)
            v = u - math.sqrt(2.0 / b) * C * (x_new - x_s)
            discrete_state.get_mutable_vector(self.command_state).SetFromVector(x_new)
            discrete_state.get_mutable_vector(self.integral_state).SetFromVector(
                context.get_discrete_state(self.integral_state).CopyToVector()
                + dt * np.append(v, 1.0)
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, **other._copy_arguments, converter=converter)

    return Impl


WaveSlave = WaveSlave_[None]


@TemplateSystem.define("PassivityObserver_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def PassivityObserver_(T: type) -> type:
    class Impl(LeafSystem_[T]):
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

        def _construct(self, size, rate=HAPTIC_RATE, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._copy_arguments = dict(size=size, rate=rate)
            self.dt = 1.0 / rate
            self._force = self.DeclareVectorInputPort("force", size)
            self._velocity = self.DeclareVectorInputPort("velocity", size)
            self.energy_state = self.DeclareDiscreteState(np.zeros(1))
            """Discrete-state group: the observed energy E [J] (``observed_energy``)."""
            self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._update)
            self.DeclareStateOutputPort("observed_energy", self.energy_state)

        def _update(self, context, discrete_state):
            force, velocity = self._force.Eval(context), self._velocity.Eval(context)
            for name, value in (("force", force), ("velocity", velocity)):
                if not all_finite(value):
                    raise system_error(
                        self, f"input port '{name}' is not finite", context, str(values(value))
                    )
            power = force @ velocity
            discrete_state.get_mutable_vector(self.energy_state).SetFromVector(
                context.get_discrete_state(self.energy_state).CopyToVector() + self.dt * power
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, **other._copy_arguments, converter=converter)

    return Impl


PassivityObserver = PassivityObserver_[None]


def WaveVariableLink(
    size: int,
    params: WaveParams = WaveParams(),
    master_to_slave: LinkParams = LinkParams(),
    slave_to_master: LinkParams = LinkParams(seed=1),
    initial_master_position: Optional[Sequence[float]] = None,
    haptic_rate: float = HAPTIC_RATE,
    pretension: float = 3.0,
    force_limit: float = 8.0,
    coupling: float = 450.0,
) -> Diagram:
    """The wave-variable channel as one Diagram: WaveMaster -> NetworkLink -> WaveSlave ->
    NetworkLink -> WaveMaster (Niemeyer and Slotine; Anderson and Spong's scattering).

    Exported inputs ``master_velocity``, ``master_position`` (cable rates [m/s] and lengths
    [m] of the master), ``slave_position`` (the slave's cable lengths in master units [m]);
    outputs ``master_force`` (cable forces [N]), ``observed_energy`` [J], ``command`` (the
    slave's cable-length command [m]) and ``command_age`` [s].
    """
    from pydrake.systems.framework import DiagramBuilder

    x0 = (
        np.zeros(size)
        if initial_master_position is None
        else np.asarray(initial_master_position, dtype=float)
    )
    builder = DiagramBuilder()
    master = builder.AddNamedSystem(
        "wave_master",
        WaveMaster(
            size, params, haptic_rate, pretension, force_limit, link_rate=master_to_slave.rate
        ),
    )
    forward = builder.AddNamedSystem(
        "link_master_to_slave",
        NetworkLink(2 * size, master_to_slave, initial=np.concatenate([np.zeros(size), x0])),
    )
    back = builder.AddNamedSystem("link_slave_to_master", NetworkLink(size, slave_to_master))
    slave = builder.AddNamedSystem(
        "wave_slave",
        WaveSlave(size, x0, params, haptic_rate, coupling, link_rate=slave_to_master.rate),
    )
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
