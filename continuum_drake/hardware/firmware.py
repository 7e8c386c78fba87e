"""The devices' firmware as LeafSystems, for the emulators: ``HaptOctFirmware`` (the Arduino
Due's on-board impedance loop, 2.2.5) and ``OctArmRegulators`` (the pressure regulators behind
their controller, 2.2.8). Each serves the wire protocol through a ``DeviceEndpoint`` and drives
the simulated device it is wired to; the emulators (``hardware.emulators``) run them paced to
the wall clock. The endpoint's port and counters live in the system, as in Drake's LCM systems.
"""

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any, Optional

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from continuum_drake.haptoct import Bound, HaptOctImpedance, ImpedanceParams
from continuum_drake.hardware.protocol import (
    FAULT_OVERRUN,
    HAPTOCT_BOUNDS,
    HAPTOCT_COMMAND,
    HAPTOCT_STATUS,
    IMUS,
    OCTARM_IMU,
    OCTARM_SETPOINT,
    OCTARM_STATUS,
    Message,
)
from continuum_drake.kinematics import block_tendon_jacobian
from continuum_drake.params import HAPTIC_RATE, HAPTOCT
from continuum_drake.slave import MuscleParams
from continuum_drake.validation import require_positive


class _LoopClock:
    """Wall-clock bookkeeping of a firmware loop: the loop rate over the last second and
    whether an update came later than two periods after the previous one (an overrun)."""

    def __init__(self, rate, clock):
        self.rate, self.clock = rate, clock
        self.measured = int(round(rate))
        self._window_start, self._ticks, self._last = None, 0, None
        self.overrun = False

    def tick(self):
        now = self.clock()
        if self._window_start is None:
            self._window_start = now
        self._ticks += 1
        if now - self._window_start >= 1.0:
            self.measured = int(round(self._ticks / (now - self._window_start)))
            self._window_start, self._ticks = now, 0
        if self._last is not None and now - self._last > 2.0 / self.rate:
            self.overrun = True  # latched until an answer reports it (``take_overrun``)
        self._last = now
        return now

    def take_overrun(self):
        """Whether an update came late since the last call (then clears the flag)."""
        overrun, self.overrun = self.overrun, False
        return overrun


def impedance_from_frame(
    values: Mapping[str, Any], num_sections: int = 3
) -> Optional[ImpedanceParams]:
    """The ``ImpedanceParams`` of a HAPTOCT_BOUNDS frame's fields (no deadband or pretension:
    the PC applies the deadband, the firmware has no pretension), or None when its values are
    invalid (a bound on a section the device does not have included)."""
    if any(values["bound_section"][k] >= num_sections for k in range(min(values["count"], 4))):
        return None
    try:
        bounds = [
            Bound(
                int(values["bound_section"][k]),
                "u" if values["bound_axis"][k] == 0 else "v",
                float(values["bound_limit"][k]),
                int(values["bound_side"][k]),
                float(values["bound_gain"][k]),
            )
            for k in range(values["count"])
        ]
        return ImpedanceParams(
            C_e=values["C_e"],
            C_de=values["C_de"],
            C_max=values["C_max"],
            force_limit=values["force_limit"],
            force_rate_limit=values["force_rate_limit"],
            l_max=[float(x) for x in values["l_max"]],
            bounds=bounds,
            error_deadband=0.0,
            pretension=0.0,
        )
    except (ValueError, IndexError, TypeError):
        return None


class _Firmware(LeafSystem):
    """What both firmwares share: the endpoint, the loop clock, and serving the line before the
    simulation starts."""

    def apply_commands(
        self,
        commands: Sequence[tuple[Message, dict[str, Any]]],
        context: Context,
        discrete_state: Optional[DiscreteValues] = None,
    ) -> None:
        """Take the (Message, fields) commands a poll returned (configuration, set points) into
        this system; sets the endpoint's BAD_COMMAND flag for this poll's answer."""
        raise NotImplementedError

    def serve_until_enabled(self, context: Context, timeout: float, period: float = 1e-3) -> float:
        """Answer the PC (HELLO, ENABLE, requests) from ``context`` (this system's) without
        advancing the simulation, until it enables the device; returns the wait [s]. Raises
        TimeoutError after ``timeout`` [s]."""
        start = self.loop.clock()
        while not self.endpoint.enabled:
            now = self.loop.clock()
            if now - start > timeout:
                raise TimeoutError(
                    f"no PC enabled the device on {self.endpoint.port.path} within {timeout:g} s"
                )
            self.apply_commands(self.endpoint.poll(now), context)
            self.endpoint.answer(now, self.status_message, **self.status(context, now))
            time.sleep(period)
        return self.loop.clock() - start


class HaptOctFirmware(_Firmware):
    """The HaptOct's on-board loop at ``rate`` (2.5 kHz): every tick it handles the serial line
    (``endpoint``), runs the impedance display (``HaptOctImpedance.step``, with the gains of the
    last HAPTOCT_BOUNDS) on the last commanded slave error, adds the commanded extra forces and
    drives the motors; it answers each request with a HAPTOCT_STATUS.

    .. pydrake_system::

        name: HaptOctFirmware
        input_ports:
        - cable_lengths
        - configuration
        output_ports:
        - cable_forces

    ``cable_lengths`` (3N) [m] from the encoders, ``configuration`` (3N) for the limit
    switches; ``cable_forces`` (3N) [N] the motor tensions. While the endpoint is ``safe``
    (disabled, watchdog, driver fault) the motors are off: zero force at once.
    """

    def __init__(
        self,
        endpoint,
        params=HAPTOCT,
        impedance=ImpedanceParams(),
        rate=HAPTIC_RATE,
        clock=time.monotonic,
    ):
        LeafSystem.__init__(self)
        require_positive("rate", rate)
        self.endpoint, self.params, self.rate = endpoint, params, float(rate)
        self.loop = _LoopClock(self.rate, clock)
        self._set_impedance(impedance)
        N = params.num_sections
        self.n = n = 3 * N
        self.home_lengths = block_tendon_jacobian([params.cable_offset] * N) @ np.tile(
            [0.0, 0.0, params.rest_length], N
        )
        self._lengths = self.DeclareVectorInputPort("cable_lengths", n)
        self._configuration = self.DeclareVectorInputPort("configuration", n)
        self.forces_state = self.DeclareDiscreteState(BasicVector(np.zeros(n)))
        """The motor tensions [N]: the impedance's plus the commanded extra, limited."""
        self.impedance_state = self.DeclareDiscreteState(BasicVector(np.zeros(n)))
        """The on-board impedance's own (rate-limited) forces [N]."""
        self.memory_state = self.DeclareDiscreteState(
            BasicVector(np.concatenate([np.zeros(2 * n), [-1.0]]))
        )
        self.command_state = self.DeclareDiscreteState(BasicVector(np.zeros(2 * n)))
        self.DeclareStateOutputPort("cable_forces", self.forces_state)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.rate, 0.0, self._update)

    def _set_impedance(self, impedance):
        self.impedance = impedance
        self._display = HaptOctImpedance(impedance, self.params, self.rate)

    def limit_bits(self, q: Sequence[float]) -> int:
        """The limit-switch bits (``protocol.limit_names``) of configuration ``q`` (3N)."""
        p, bits, eps = self.params, 0, 1e-9
        for i in range(p.num_sections):
            u, v, s = q[3 * i : 3 * i + 3]
            bits |= (s <= p.rest_length + eps) << (3 * i)
            bits |= (s >= p.max_length - eps) << (3 * i + 1)
            bits |= (math.hypot(u, v) >= p.max_bend - eps) << (3 * i + 2)
        return bits

    def apply_commands(
        self,
        commands: Sequence[tuple[Message, dict[str, Any]]],
        context: Context,
        discrete_state: Optional[DiscreteValues] = None,
    ) -> None:
        """Apply the commands of an endpoint poll: HAPTOCT_COMMAND to the command state (of
        ``discrete_state``, or of ``context`` when None), HAPTOCT_BOUNDS to the impedance;
        ``endpoint.bad_command`` says whether one was invalid (reported in this poll's answer)."""
        bad = False
        for message, values in commands:
            if message is HAPTOCT_COMMAND:
                received = np.concatenate([values["slave_error"], values["cable_forces"]])
                if np.all(np.isfinite(received)):
                    if discrete_state is None:
                        context.SetDiscreteState(self.command_state, received)
                    else:
                        discrete_state.get_mutable_vector(self.command_state).SetFromVector(
                            received
                        )
                else:
                    bad = True
            elif message is HAPTOCT_BOUNDS:
                impedance = impedance_from_frame(values, self.params.num_sections)
                if impedance is None:
                    bad = True
                else:
                    self._set_impedance(impedance)
        self.endpoint.bad_command = bad  # reported in this poll's answer

    def _update(self, context, discrete_state):
        now = self.loop.tick()
        endpoint, n = self.endpoint, self.n
        was_safe = endpoint.safe
        self.apply_commands(endpoint.poll(now), context, discrete_state)
        command = discrete_state.get_vector(self.command_state).CopyToVector()
        lengths = self._lengths.Eval(context)
        if endpoint.safe:  # motors off at once; a command from before a trip is not shown after it
            forces = own = np.zeros(n)
            if not was_safe:
                command = np.zeros(2 * n)
                discrete_state.get_mutable_vector(self.command_state).SetFromVector(command)
        else:
            own = context.get_discrete_state(self.impedance_state).CopyToVector()
            memory = context.get_discrete_state(self.memory_state).CopyToVector()
            own, new_memory = self._display.step(
                own, memory, lengths, command[:n], context.get_time()
            )
            if new_memory is not None:
                discrete_state.get_mutable_vector(self.memory_state).SetFromVector(new_memory)
            forces = np.clip(own + command[n:], 0.0, self.impedance.force_limit)
        discrete_state.get_mutable_vector(self.impedance_state).SetFromVector(own)
        discrete_state.get_mutable_vector(self.forces_state).SetFromVector(forces)
        if endpoint.pending_answer:  # a STATUS only for a poll that received a packet
            endpoint.answer(
                now,
                HAPTOCT_STATUS,
                extra_faults=FAULT_OVERRUN if self.loop.take_overrun() else 0,
                **self.status(context, now, forces),
            )

    status_message = HAPTOCT_STATUS

    def status(
        self, context: Context, now: float, forces: Optional[np.ndarray] = None
    ) -> dict[str, Any]:
        """The HAPTOCT_STATUS fields (but faults and echo_seq) of ``context`` at wall time
        ``now`` [s]."""
        lengths = self._lengths.Eval(context)
        if forces is None:
            forces = context.get_discrete_state(self.forces_state).CopyToVector()
        counts = np.rint((lengths - self.home_lengths) / self.params.encoder_resolution).astype(int)
        return dict(
            device_time_us=int(1e6 * now) & 0xFFFFFFFF,
            counts=counts.tolist(),
            limits=self.limit_bits(self._configuration.Eval(context)),
            loop_rate_hz=self.loop.measured,
            forces=list(forces),
        )


class OctArmRegulators(_Firmware):
    """The OctArm's proportional pressure regulators behind their serial controller: each
    muscle pressure follows its set point with a first-order lag of ``time_constant`` [s]
    (chosen); the controller answers each request with an OCTARM_STATUS.

    .. pydrake_system::

        name: OctArmRegulators
        input_ports:
        - muscle_lengths
        - angular_velocity (optional)
        - specific_force (optional)
        output_ports:
        - pressures

    ``muscle_lengths`` (3N) [m] the string encoders' reading (the plant's tendon lengths),
    ``pressures`` (3N) [Pa] in the muscles. With the IMUs' readings connected
    (``angular_velocity`` [rad/s] and ``specific_force`` [m/s^2], 3 x ``IMUS`` each, as
    ``sensing.ImuArray`` gives them) every STATUS is followed by an OCTARM_IMU. While the
    endpoint is ``safe`` the regulators hold the pressures they have (the arm stays where it
    is). A set point that is not finite or
    outside [0, p_max] is ignored and flagged BAD_COMMAND.
    """

    def __init__(
        self,
        endpoint,
        num_sections=3,
        muscles=MuscleParams(),
        time_constant=0.03,
        rate=500.0,
        clock=time.monotonic,
    ):
        LeafSystem.__init__(self)
        require_positive("rate", rate)
        require_positive("time_constant", time_constant)
        self.endpoint, self.muscles, self.rate = endpoint, muscles, float(rate)
        self.loop = _LoopClock(self.rate, clock)
        self._keep = math.exp(-1.0 / (self.rate * time_constant))
        self._p_max = float(np.float32(muscles.p_max)) * (1 + 1e-6)
        self.n = n = 3 * num_sections
        self._lengths = self.DeclareVectorInputPort("muscle_lengths", n)
        self._gyros = self.DeclareVectorInputPort("angular_velocity", 3 * IMUS)
        self._accelerometers = self.DeclareVectorInputPort("specific_force", 3 * IMUS)
        rest = np.full(n, muscles.p_rest)
        self.pressures_state = self.DeclareDiscreteState(BasicVector(rest))
        self.setpoint_state = self.DeclareDiscreteState(BasicVector(rest))
        self.DeclareStateOutputPort("pressures", self.pressures_state)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.rate, 0.0, self._update)

    def apply_commands(
        self,
        commands: Sequence[tuple[Message, dict[str, Any]]],
        context: Context,
        discrete_state: Optional[DiscreteValues] = None,
    ) -> None:
        """Apply the OCTARM_SETPOINT commands of an endpoint poll to the set-point state (of
        ``discrete_state``, or of ``context`` when None); ``endpoint.bad_command`` says whether
        one was invalid (reported in this poll's answer)."""
        bad = False
        for message, values in commands:
            if message is OCTARM_SETPOINT:
                received = np.asarray(values["pressures"])
                # float32 on the wire: a set point at p_max may arrive a few ulps above it.
                if np.all(np.isfinite(received)) and np.all(
                    (received >= 0) & (received <= self._p_max)
                ):
                    received = np.minimum(received, self.muscles.p_max)
                    if discrete_state is None:
                        context.SetDiscreteState(self.setpoint_state, received)
                    else:
                        discrete_state.get_mutable_vector(self.setpoint_state).SetFromVector(
                            received
                        )
                else:
                    bad = True
        self.endpoint.bad_command = bad  # reported in this poll's answer

    def _update(self, context, discrete_state):
        now = self.loop.tick()
        endpoint = self.endpoint
        pressures = context.get_discrete_state(self.pressures_state).CopyToVector()
        self.apply_commands(endpoint.poll(now), context, discrete_state)
        setpoint = discrete_state.get_vector(self.setpoint_state).CopyToVector()
        if endpoint.safe:
            setpoint = pressures  # hold
        pressures = setpoint + self._keep * (pressures - setpoint)
        discrete_state.get_mutable_vector(self.setpoint_state).SetFromVector(setpoint)
        discrete_state.get_mutable_vector(self.pressures_state).SetFromVector(pressures)
        if endpoint.pending_answer:
            endpoint.answer(
                now,
                OCTARM_STATUS,
                extra_faults=FAULT_OVERRUN if self.loop.take_overrun() else 0,
                **self.status(context, now, pressures),
            )
            if self._gyros.HasValue(context) and self._accelerometers.HasValue(context):
                endpoint.report(
                    now,
                    OCTARM_IMU,
                    device_time_us=int(1e6 * now) & 0xFFFFFFFF,
                    angular_velocity=list(self._gyros.Eval(context)),
                    specific_force=list(self._accelerometers.Eval(context)),
                )

    status_message = OCTARM_STATUS

    def status(
        self, context: Context, now: float, pressures: Optional[np.ndarray] = None
    ) -> dict[str, Any]:
        """The OCTARM_STATUS fields (but faults and echo_seq) of ``context`` at wall time
        ``now`` [s]."""
        if pressures is None:
            pressures = context.get_discrete_state(self.pressures_state).CopyToVector()
        return dict(
            device_time_us=int(1e6 * now) & 0xFFFFFFFF,
            pressures=list(pressures),
            muscle_lengths=list(self._lengths.Eval(context)),
        )
