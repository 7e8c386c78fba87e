"""LeafSystems for the real devices: ``HaptOctSerial`` (the HaptOct master over serial USB) and
``OctArmValves`` (the OctArm's pressure regulators over serial). Each has the ports of the
simulated part it replaces, so ``AddHaptOctMaster`` and ``AddOctArmSlave`` take either, and a
``link_status`` output (``LINK_STATUS_FIELDS``) that reports every error of its line.

Like Drake's LCM systems, a driver talks to the outside world: its port, decoder and counters
live in the system (one driver serves one simulation at a time, paced to the wall clock);
what the rest of the diagram reads is discrete state in the Context, updated every 1/rate s.
"""

import math
import time
from dataclasses import fields
from typing import Any

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from continuum_drake._scalar import all_finite
from continuum_drake.haptoct import ImpedanceParams
from continuum_drake.hardware.client import (
    DEFAULT_BAUDRATE,
    SESSION_STATES,
    DeviceClient,
    LinkErrors,
)
from continuum_drake.hardware.protocol import (
    HAPTOCT_BOUNDS,
    HAPTOCT_COMMAND,
    HAPTOCT_STATUS,
    IMUS,
    MAX_BOUNDS,
    OCTARM_IMU,
    OCTARM_SETPOINT,
    OCTARM_STATUS,
    Message,
)
from continuum_drake.kinematics import block_tendon_jacobian
from continuum_drake.params import HAPTOCT, HaptOctParams
from continuum_drake.slave import MuscleParams
from continuum_drake.validation import require_instance, require_positive

LINK_STATUS_FIELDS = (
    "state",
    "stalled",
    "faults",
    "status_age",
    "round_trip",
    "device_loop_rate",
) + tuple(f.name for f in fields(LinkErrors))
"""The ``link_status`` output of a driver: session state (index in ``client.SESSION_STATES``),
stalled (0/1), the device's fault flags (``protocol.FAULT_*``), time since the last STATUS [s],
the last request-reply round trip [s], the device's loop rate [Hz], then the counts of
``client.LinkErrors``."""


def link_status_index(name: str) -> int:
    """Position of ``name`` in ``LINK_STATUS_FIELDS``."""
    return LINK_STATUS_FIELDS.index(name)


def _link_status(client, now, last_status_time, loop_rate):
    e = client.errors
    e.disconnects, e.write_errors = client.connection.disconnects, client.connection.write_errors
    age = now - last_status_time if last_status_time is not None else math.inf
    return np.array(
        [
            SESSION_STATES.index(client.state),
            float(client.stalled),
            client.faults,
            min(age, 1e9),
            client.round_trip,
            loop_rate,
        ]
        + e.as_list(),
        dtype=float,
    )


def _check_timing(rate, watchdog_ms, stall_timeout):
    """The device's watchdog and the stall timeout must outlast two command periods."""
    require_positive("rate", rate)
    period_ms = 1e3 / rate
    if not (
        isinstance(watchdog_ms, (int, np.integer))
        and 10 <= watchdog_ms <= 1000
        and watchdog_ms > 2 * period_ms
    ):
        raise ValueError(
            f"watchdog_ms must be an integer in [10, 1000] and above two command periods "
            f"({2 * period_ms:g} ms at {rate:g} Hz), got {watchdog_ms!r}"
        )
    require_positive("stall_timeout", stall_timeout)
    if stall_timeout <= 2.0 / rate:
        raise ValueError(
            f"stall_timeout must be above two command periods ({2e3 / rate:g} ms at {rate:g} Hz), "
            f"got {stall_timeout} s"
        )


def impedance_frames(impedance: ImpedanceParams) -> list[tuple[Message, dict[str, Any]]]:
    """The HAPTOCT_BOUNDS frame fields of ``impedance`` (an ``ImpedanceParams``)."""
    if len(impedance.bounds) > MAX_BOUNDS:
        raise ValueError(
            f"impedance.bounds: the device takes at most {MAX_BOUNDS} bounds, got "
            f"{len(impedance.bounds)}"
        )
    pad = MAX_BOUNDS - len(impedance.bounds)
    bounds = impedance.bounds
    return [
        (
            HAPTOCT_BOUNDS,
            dict(
                C_e=impedance.C_e,
                C_de=impedance.C_de,
                C_max=impedance.C_max,
                force_limit=impedance.force_limit,
                force_rate_limit=impedance.force_rate_limit,
                l_max=list(impedance.l_max),
                count=len(bounds),
                bound_section=[b.section for b in bounds] + [0] * pad,
                bound_axis=[0 if b.axis == "u" else 1 for b in bounds] + [0] * pad,
                bound_side=[b.side for b in bounds] + [1] * pad,
                bound_limit=[b.limit for b in bounds] + [0.0] * pad,
                bound_gain=[b.gain for b in bounds] + [1.0] * pad,
            ),
        )
    ]


class _SerialDriver(LeafSystem):
    """What both drivers share: a ``DeviceClient``, state groups that are also output ports,
    and the periodic exchange with the device."""

    def _declare_outputs(self, groups, rate):
        """One discrete-state group and state output port per {name: initial value}; the
        exchange (``_update``) every 1/rate s."""
        self._groups = {}
        for name, value in groups.items():
            self._groups[name] = self.DeclareDiscreteState(BasicVector(value))
            self.DeclareStateOutputPort(name, self._groups[name])
        self._last_status_time = None
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)

    @property
    def path(self):
        return self.client.path

    def close(self):
        """Disable the device (HaptOct: motors off; OctArm: regulators hold) and close the port."""
        self.client.close()


class HaptOctSerial(_SerialDriver):
    """The HaptOct over serial USB: the device runs the impedance display on board at 2.5 kHz
    (2.2.5) and exchanges one request and one reply with the PC every 1/rate s.

    .. pydrake_system::

        name: HaptOctSerial
        input_ports:
        - slave_error
        - cable_forces
        output_ports:
        - cable_lengths
        - configuration
        - velocity
        - displayed_forces
        - limit_switches
        - link_status

    ``slave_error`` (3N) [m of master cable length] goes to the on-board impedance (what
    ``HaptOctImpedance.slave_error`` takes in the simulation); ``cable_forces`` (3N) [N] are added
    on board (the wave and model-mediated channels; zeros for the direct channel). ``cable_lengths``
    (3N) [m] from the encoder counts (counted from the homed rest position), ``configuration`` (3N)
    (u, v, s per section, eq. 2.6-2.8 inverted), ``velocity`` (3N) from successive readings over the
    device's clock (zero without a reading for ``stall_timeout``), ``displayed_forces`` (3N) [N] the
    tensions the motors display, ``limit_switches`` (3N) 0/1 per ``protocol.limit_names``,
    ``link_status`` (``LINK_STATUS_FIELDS``). When the line is down every output holds its last
    value and ``link_status`` says why; the device's own watchdog turns the motors off.

    On connection the driver sends ``impedance`` (gains, force limit and up to 4 bounds) to the
    device. ``impedance.error_deadband`` is applied here, before sending; its ``pretension``
    must be 0. Non-finite inputs raise ValueError naming the port (nothing is sent).
    """

    def __init__(
        self,
        path,
        params=HAPTOCT,
        impedance=ImpedanceParams(),
        rate=500.0,
        watchdog_ms=100,
        stall_timeout=0.05,
        baudrate=DEFAULT_BAUDRATE,
        clock=time.monotonic,
    ):
        LeafSystem.__init__(self)
        require_instance("params", params, HaptOctParams)
        require_instance("impedance", impedance, ImpedanceParams)
        require_positive("rate", rate)
        if impedance.pretension:
            raise ValueError(
                "impedance.pretension must be 0 on the HaptOct (the firmware has no pretension)"
            )
        bad = [b.section for b in impedance.bounds if b.section >= params.num_sections]
        if bad:
            raise ValueError(
                f"impedance.bounds: sections {bad} out of range (the HaptOct has "
                f"{params.num_sections})"
            )
        _check_timing(rate, watchdog_ms, stall_timeout)
        self.params, self.impedance, self.rate, self.clock = params, impedance, float(rate), clock
        frames = impedance_frames(impedance)
        for message, fields_ in frames:
            message.pack(
                **fields_
            )  # a value the wire cannot carry fails here, not in the handshake
        self.client = DeviceClient(
            path,
            "haptoct",
            HAPTOCT_STATUS,
            configure=lambda: frames,
            watchdog_ms=watchdog_ms,
            stall_timeout=stall_timeout,
            baudrate=baudrate,
        )
        N = params.num_sections
        n = 3 * N
        self.N, self.n = N, n
        self.cable_jacobian = block_tendon_jacobian([params.cable_offset] * N)
        self._config_of_lengths = np.linalg.inv(self.cable_jacobian)
        rest = np.tile([0.0, 0.0, params.rest_length], N)
        self.home_lengths = self.cable_jacobian @ rest
        """Cable lengths [m] at zero counts: the straight device at rest length, where it homes."""
        self.resolution = params.encoder_resolution
        self._slave_error = self.DeclareVectorInputPort("slave_error", n)
        self._cable_forces = self.DeclareVectorInputPort("cable_forces", n)
        groups = {
            "cable_lengths": self.home_lengths,
            "configuration": rest,
            "velocity": np.zeros(n),
            "displayed_forces": np.zeros(n),
            "limit_switches": np.zeros(n),
            "link_status": np.zeros(len(LINK_STATUS_FIELDS)),
        }
        self._device_time = None
        self._loop_rate = 0.0
        self._declare_outputs(groups, self.rate)

    def _update(self, context, discrete_state):
        error = self._slave_error.Eval(context)
        extra = self._cable_forces.Eval(context)
        for name, value in (("slave_error", error), ("cable_forces", extra)):
            if not all_finite(value):
                raise ValueError(f"HaptOctSerial input port '{name}' is not finite: {value}")
        now = self.clock()
        statuses = self.client.poll(now)
        groups = self._groups
        if statuses:
            status = statuses[-1]
            lengths = self.home_lengths + self.resolution * np.asarray(
                status["counts"], dtype=float
            )
            q = self._config_of_lengths @ lengths
            previous = context.get_discrete_state(groups["configuration"]).CopyToVector()
            device_time = status["device_time_us"]
            if self._device_time is not None and device_time != self._device_time:
                dt = ((device_time - self._device_time) & 0xFFFFFFFF) * 1e-6
                discrete_state.get_mutable_vector(groups["velocity"]).SetFromVector(
                    (q - previous) / dt
                )
            self._device_time = device_time
            self._last_status_time = now
            self._loop_rate = float(status["loop_rate_hz"])
            bits = status["limits"]
            discrete_state.get_mutable_vector(groups["cable_lengths"]).SetFromVector(lengths)
            discrete_state.get_mutable_vector(groups["configuration"]).SetFromVector(q)
            discrete_state.get_mutable_vector(groups["displayed_forces"]).SetFromVector(
                np.asarray(status["forces"])
            )
            discrete_state.get_mutable_vector(groups["limit_switches"]).SetFromVector(
                [(bits >> k) & 1 for k in range(self.n)]
            )
        elif (
            self._last_status_time is None
            or now - self._last_status_time > self.client.stall_timeout
        ):
            # No fresh reading: the device's motion is unknown, not the last one measured.
            discrete_state.get_mutable_vector(groups["velocity"]).SetFromVector(np.zeros(self.n))
        deadband = self.impedance.error_deadband
        if deadband > 0:
            error = np.maximum(error - deadband, 0.0) + np.minimum(error + deadband, 0.0)
        self.client.command(HAPTOCT_COMMAND, now, slave_error=error, cable_forces=extra)
        discrete_state.get_mutable_vector(groups["link_status"]).SetFromVector(
            _link_status(self.client, now, self._last_status_time, self._loop_rate)
        )


class OctArmValves(_SerialDriver):
    """The OctArm's pressure regulators over serial: set points out, measured pressures and
    muscle lengths (the string encoders of 2.2.8) back, every 1/rate s.

    .. pydrake_system::

        name: OctArmValves
        input_ports:
        - pressures
        output_ports:
        - tendon_lengths
        - measured_pressures
        - angular_velocity
        - specific_force
        - status_sequence
        - imu_sequence
        - link_status

    ``pressures`` (3N) [Pa] the set points (what the simulated muscles take; values outside
    [0, ``muscles.p_max``] are clipped); ``tendon_lengths`` (3N) [m] the muscle lengths (the
    port ``PccPlant`` gives the slave controller), ``measured_pressures`` (3N) [Pa], the IMUs'
    ``angular_velocity`` [rad/s] and ``specific_force`` [m/s^2] (3 x ``IMUS``, from
    OCTARM_IMU), the counts of STATUS and OCTARM_IMU received (``status_sequence``,
    ``imu_sequence``: what a state estimator's ``<channel>_sequence`` inputs take), and
    ``link_status`` (``LINK_STATUS_FIELDS``). When the line is down the outputs hold and the
    regulators' own watchdog holds their pressures. Non-finite inputs raise ValueError.
    """

    def __init__(
        self,
        path,
        rest_lengths,
        muscles=MuscleParams(),
        rate=250.0,
        watchdog_ms=100,
        stall_timeout=0.05,
        baudrate=DEFAULT_BAUDRATE,
        clock=time.monotonic,
    ):
        LeafSystem.__init__(self)
        require_instance("muscles", muscles, MuscleParams)
        require_positive("rate", rate)
        rest = np.asarray(rest_lengths, dtype=float)
        if rest.ndim != 1 or rest.size % 3 or not all_finite(rest):
            raise ValueError(
                f"rest_lengths must be 3N finite muscle lengths [m], got shape {rest.shape}"
            )
        _check_timing(rate, watchdog_ms, stall_timeout)
        self.muscles, self.rate, self.clock = muscles, float(rate), clock
        self._p_max = float(
            np.nextafter(np.float32(muscles.p_max), np.float32(0))
        )  # still <= p_max in float32
        self.n = n = rest.size
        self.client = DeviceClient(
            path,
            "octarm",
            OCTARM_STATUS,
            reports=(OCTARM_IMU,),
            watchdog_ms=watchdog_ms,
            stall_timeout=stall_timeout,
            baudrate=baudrate,
        )
        self._pressures = self.DeclareVectorInputPort("pressures", n)
        self._declare_outputs(
            {
                "tendon_lengths": rest,
                "measured_pressures": np.full(n, muscles.p_rest),
                "angular_velocity": np.zeros(3 * IMUS),
                "specific_force": np.zeros(3 * IMUS),
                "status_sequence": np.zeros(1),
                "imu_sequence": np.zeros(1),
                "link_status": np.zeros(len(LINK_STATUS_FIELDS)),
            },
            self.rate,
        )

    def _update(self, context, discrete_state):
        pressures = self._pressures.Eval(context)
        if not all_finite(pressures):
            raise ValueError(f"OctArmValves input port 'pressures' is not finite: {pressures}")
        now = self.clock()
        statuses = self.client.poll(now)
        if statuses:
            status = statuses[-1]
            self._last_status_time = now
            discrete_state.get_mutable_vector(self._groups["tendon_lengths"]).SetFromVector(
                np.asarray(status["muscle_lengths"])
            )
            discrete_state.get_mutable_vector(self._groups["measured_pressures"]).SetFromVector(
                np.asarray(status["pressures"])
            )
        imu = self.client.latest_reports.get(OCTARM_IMU.name)
        if imu is not None:
            for name in ("angular_velocity", "specific_force"):
                discrete_state.get_mutable_vector(self._groups[name]).SetFromVector(
                    np.asarray(imu[name])
                )
        received = context.get_discrete_state(self._groups["status_sequence"]).get_value()[0]
        for name, count in (
            ("status_sequence", received + len(statuses)),
            ("imu_sequence", self.client.report_counts.get(OCTARM_IMU.name, 0)),
        ):
            discrete_state.get_mutable_vector(self._groups[name]).SetFromVector([float(count)])
        self.client.command(OCTARM_SETPOINT, now, pressures=np.clip(pressures, 0.0, self._p_max))
        discrete_state.get_mutable_vector(self._groups["link_status"]).SetFromVector(
            _link_status(
                self.client,
                now,
                self._last_status_time,
                float(self.client.info["loop_rate_hz"]) if self.client.info else 0.0,
            )
        )
