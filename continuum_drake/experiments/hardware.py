"""2.2.9's experiments with devices on serial lines: ``run_emulator`` serves an emulated HaptOct
or OctArm on a pseudo-terminal (``continuum-drake emulate``), ``run_hardware_teleoperation``
runs the PC between a HaptOct and an OctArm, real or emulated (``continuum-drake hardware``).
Everything is paced to the wall clock.
"""

import contextlib
import math
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, Optional, TextIO

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from continuum_drake.data.recorder import recording_from
from continuum_drake.distributed.systems import percentiles_ms
from continuum_drake.experiments.teleoperation import EXPERIMENTS, experiment_config
from continuum_drake.hardware.client import SESSION_STATES, LinkErrors
from continuum_drake.hardware.drivers import HaptOctSerial, OctArmValves, link_status_index
from continuum_drake.hardware.emulators import AddHaptOctEmulator, AddOctArmEmulator
from continuum_drake.hardware.endpoint import DeviceEndpoint, FaultSchedule, PtyPort
from continuum_drake.hardware.protocol import DEVICE_HAPTOCT, DEVICE_OCTARM, fault_names
from continuum_drake.kinematics import tendon_lengths
from continuum_drake.sensing import SENSING
from continuum_drake.simulation import one_blas_thread
from continuum_drake.slave import SlaveControllerParams
from continuum_drake.teleop import CHANNELS, AddTeleoperation, channel_config, slave_model
from continuum_drake.teleop.recording import teleoperation_recording
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
    require_rate,
    require_time,
)

DEVICES = ("haptoct", "octarm")


def _say(stream, text):
    print(text, file=stream, flush=True)


@dataclass
class EmulatorConfig:
    """Settings of ``continuum-drake emulate``."""

    device: str = "haptoct"
    """``DEVICES``: which device to emulate."""
    experiment: str = "unknown_obstacle"
    """The 2.2.9 experiment whose operator (HaptOct) or surface (OctArm) the emulator holds."""
    link: str = ""
    """A symlink kept pointing at the current pty (it survives an unplug); "" for none."""
    duration: Optional[float] = None
    """Seconds to run after the PC enables the device (None: until SIGTERM / SIGINT)."""
    faults: str = ""
    """Faults to inject (``endpoint.FaultSchedule``), times from when the PC enabled the device."""
    seed: int = 0
    """Seed of the injected faults' random bytes."""
    wait_timeout: float = 60.0
    """How long to wait for a PC to enable the device [s]."""

    def __post_init__(self):
        require_fields(self)
        require_choice("device", self.device, DEVICES)
        require_choice("experiment", self.experiment, EXPERIMENTS)
        if self.duration is not None:
            require_positive("duration", self.duration)
        FaultSchedule.parse(self.faults)
        require_int("seed", self.seed, 0)
        require_positive("wait_timeout", self.wait_timeout)


class _Stop:
    """Set by SIGTERM / SIGINT: the emulator finishes its step and unplugs."""

    def __init__(self):
        self.requested = False
        self._previous = {}

    def __enter__(self):
        for sig in (signal.SIGTERM, signal.SIGINT):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.requested = True

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def _terminate_as_exit() -> Iterator[None]:
    """SIGTERM ends the program as SystemExit (status 143) rather than at once, so that
    ``finally`` blocks run (the emulator then removes its link); restored afterwards. Only
    the main thread can install a handler: elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminate(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_emulator(
    config: Optional[EmulatorConfig] = None,
    out: Optional[TextIO] = None,
    stream: Optional[TextIO] = None,
) -> dict[str, Any]:
    """Serve the emulated device of ``config`` (``EmulatorConfig``): print the device path on
    the first line of ``out`` (stdout), wait for a PC to enable it, then run paced to the wall
    clock until ``duration`` or a signal; returns a summary dict (progress on ``stream``)."""
    config = EmulatorConfig() if config is None else config
    out = sys.stdout if out is None else out
    stream = sys.stderr if stream is None else stream
    teleop = replace(experiment_config(config.experiment), with_slave=True)
    with _terminate_as_exit():  # SIGTERM too removes the link
        port = PtyPort(config.link or None)
        try:
            print(port.path, file=out, flush=True)
            kind = DEVICE_HAPTOCT if config.device == "haptoct" else DEVICE_OCTARM
            builder = DiagramBuilder()
            if config.device == "haptoct":
                endpoint = DeviceEndpoint(
                    port,
                    kind,
                    teleop.haptic_rate,
                    info=dict(counts_per_turn=2000, spool_diameter_um=25400),
                )
                emulator = AddHaptOctEmulator(builder, teleop, endpoint)
                firmware = emulator.firmware
                logged = {
                    "cable_forces": firmware.GetOutputPort("cable_forces"),
                    "configuration": emulator.haptoct_device.GetOutputPort("configuration"),
                }
            else:
                endpoint = DeviceEndpoint(port, kind, 500)
                emulator = AddOctArmEmulator(builder, teleop, endpoint)
                firmware = emulator.regulators
                logged = {
                    "pressures": firmware.GetOutputPort("pressures"),
                    "section_bends": emulator.octarm.GetOutputPort("section_bends"),
                }
                if emulator.surface is not None:
                    logged["contact_force"] = emulator.surface.GetOutputPort("contact_force")
            loggers = {
                name: LogVectorOutput(port_, builder, 0.01) for name, port_ in logged.items()
            }
            diagram = builder.Build()
            simulator = Simulator(diagram)
            context = simulator.get_mutable_context()
            _say(
                stream,
                f"emulate {config.device}: serving {port.path} ({port.device}); waiting for a PC "
                f"(timeout {config.wait_timeout:g} s)",
            )
            waited = firmware.serve_until_enabled(
                firmware.GetMyContextFromRoot(context), config.wait_timeout
            )
            _say(stream, f"emulate {config.device}: enabled after {waited:.1f} s; running")
            start = firmware.loop.clock()
            endpoint.schedule = FaultSchedule(config.faults, config.seed, origin=start)
            simulator.set_target_realtime_rate(1.0)
            with _Stop() as stop, one_blas_thread():
                simulator.Initialize()
                t, next_report = 0.0, 1.0
                while not stop.requested and (
                    config.duration is None or t < config.duration - 1e-9
                ):
                    t = context.get_time() + 0.05
                    if config.duration is not None:
                        t = min(t, config.duration)
                    simulator.AdvanceTo(t)
                    if t >= next_report:
                        _say(
                            stream,
                            f"  {config.device}: {t:5.1f} s  received {endpoint.received}  "
                            f"flags {fault_names(endpoint.faults) or ['none']}",
                        )
                        next_report += 1.0
            wall = firmware.loop.clock() - start
            summary = {
                "device": config.device,
                "path": port.path,
                "duration_s": context.get_time(),
                "real_time_factor": context.get_time() / wall if wall > 0 else math.nan,
                "waited_s": waited,
                "received": endpoint.received,
                "sent": endpoint.sent,
                "loop_rate_hz": firmware.loop.measured,
                "dropped_writes": port.dropped_writes,
            }
            for name, logger in loggers.items():
                data = logger.FindLog(context).data()
                if name == "contact_force":
                    summary["max_contact_force_N"] = float(data.max()) if data.size else 0.0
                    summary["contact_time_fraction"] = (
                        float((data > 0).mean()) if data.size else 0.0
                    )
                if name == "cable_forces":
                    summary["max_cable_force_N"] = float(data.max()) if data.size else 0.0
            return summary
        finally:
            port.close()


@dataclass
class HardwareTeleopConfig:
    """Settings of ``continuum-drake hardware``: the PC between a HaptOct and an OctArm."""

    haptoct: str = ""
    """Serial device of the HaptOct (e.g. /dev/ttyACM0, or what ``emulate haptoct`` printed)."""
    octarm: str = ""
    """Serial device of the OctArm's regulators."""
    experiment: str = "unknown_obstacle"
    """The 2.2.9 experiment whose gains and link the loop uses."""
    delay: float = 0.0
    """Emulated one-way delay between the two sides [s] (``NetworkLink``)."""
    duration: float = 10.0
    """Run length [s] after both devices are ready."""
    haptoct_rate: float = 500.0
    """Request-reply rate with the HaptOct [Hz] (the dissertation's link reached 26 Hz)."""
    octarm_rate: float = 250.0
    """Request-reply rate with the regulators [Hz] (the slave controller's rate)."""
    watchdog_ms: int = 100
    """The devices' watchdog period [ms]."""
    wait_timeout: float = 30.0
    """How long to wait for both devices [s]."""
    log_period: float = 0.01
    channel: str = "direct"
    """The channel between the two sides (``teleop.CHANNELS``)."""
    sensing: str = "ground_truth"
    """``sensing.SENSING``: "estimated" runs the state and contact estimators on the OctArm's
    encoders, pressures and IMUs (protocol version 2); the model-mediated channel needs it."""
    law: str = "pd"
    """The slave controller's law (``control_settings.LAWS``): "pd" or "mpc", whose deadline is
    the controller period (``SlaveControllerParams.for_real_time``)."""
    feedforward: str = "none"
    """The PD's model feed-forward (``slave.FEEDFORWARDS``)."""
    bag: str = ""
    """Record the run as a rosbag2 folder here (MCAP; "": none; docs/data.md)."""
    foxglove_port: int = -1
    """Serve the recorded topics live to Foxglove on this port (-1: none; 0: a free one)."""

    def __post_init__(self):
        require_fields(self)
        require_choice("experiment", self.experiment, EXPERIMENTS)
        require_choice("channel", self.channel, CHANNELS)
        require_choice("sensing", self.sensing, SENSING)
        SlaveControllerParams(law=self.law, feedforward=self.feedforward)  # checks both
        if channel_config(self.channel).renders_locally and self.sensing != "estimated":
            raise ValueError(
                f"sensing must be 'estimated' with channel {self.channel!r}: its environment "
                "estimator needs section bends and contact forces, which a real OctArm's "
                "regulators do not measure"
            )
        if not self.haptoct or not self.octarm:
            raise ValueError("haptoct and octarm must name serial devices (e.g. /dev/ttyACM0)")
        require_nonnegative("delay", self.delay)
        for name in ("duration", "wait_timeout", "log_period"):
            require_time(name, getattr(self, name))
        for name in ("haptoct_rate", "octarm_rate"):
            require_rate(name, getattr(self, name))
        require_int("watchdog_ms", self.watchdog_ms, 10, 1000)
        recording_from(self.bag, self.foxglove_port)  # checks both


def wait_for_devices(
    drivers: Sequence[HaptOctSerial | OctArmValves],
    timeout: float,
    stream: TextIO,
    period: float = 0.002,
) -> float:
    """Poll every driver's client until all are ready; returns the wait [s]. Raises TimeoutError
    naming the devices that did not answer."""
    start = time.monotonic()
    _say(
        stream,
        "hardware: waiting for " + ", ".join(d.path for d in drivers) + f" (timeout {timeout:g} s)",
    )
    while True:
        now = time.monotonic()
        for driver in drivers:
            driver.client.poll(now)
            driver.client.heartbeat(now)
        if all(d.client.ready for d in drivers):
            waited = time.monotonic() - start
            _say(stream, f"hardware: devices ready after {waited:.1f} s; running")
            return waited
        if now - start > timeout:
            missing = [
                f"{d.path} ({d.client.state}: {d.client.connection.last_error or 'no answer'})"
                for d in drivers
                if not d.client.ready
            ]
            raise TimeoutError(
                f"hardware: no answer within {timeout:g} s from " + ", ".join(missing)
            )
        time.sleep(period)


def sensing_summary(signals: dict[str, np.ndarray]) -> dict[str, Any]:
    """What a run on a real (or emulated) OctArm's readings reports of them, from the logged
    signals it has: the IMU readings received, the largest estimated contact moment [N m] and
    the share of time the environment model was valid."""
    summary = {}
    if "imu_sequence" in signals:
        summary["imu_readings"] = int(signals["imu_sequence"][-1, 0])
    if "estimated_contact_forces" in signals:
        summary["max_estimated_contact_moment"] = float(
            np.abs(signals["estimated_contact_forces"]).max()
        )
    if "environment_model" in signals:
        summary["environment_model_valid_fraction"] = float(
            (signals["environment_model"][:, 0] > 0.5).mean()
        )
    return summary


def mpc_summary(signals: dict[str, np.ndarray]) -> dict[str, Any]:
    """With the predictive controller (law "mpc"): the share of logged samples whose last update
    used the fallback (a failed or late solve) and the logged solve times' 99th percentile [ms]."""
    if "mpc_fallback" not in signals:
        return {}
    solve = signals["mpc_solve_time"][:, 0]
    if not len(solve):
        return {"mpc_fallback_fraction": 0.0, "mpc_solve_ms_p99": 0.0}
    return {
        "mpc_fallback_fraction": float((signals["mpc_fallback"][:, 0] > 0.5).mean()),
        "mpc_solve_ms_p99": float(1e3 * np.percentile(solve, 99)),
    }


def _link_summary(prefix, status_log, client):
    rt = status_log[:, link_status_index("round_trip")]
    p50, p99 = percentiles_ms(rt[np.isfinite(rt)], 50, 99)
    ready = status_log[:, link_status_index("state")] == SESSION_STATES.index("ready")
    summary = {
        f"{prefix}_round_trip_ms_p50": p50,
        f"{prefix}_round_trip_ms_p99": p99,
        f"{prefix}_ready_fraction": float(ready.mean()),
    }
    for name, count in zip((f.name for f in fields(LinkErrors)), client.errors.as_list()):
        summary[f"{prefix}_{name}"] = int(count)
    return summary


def run_hardware_teleoperation(
    config: HardwareTeleopConfig, stream: Optional[TextIO] = None
) -> tuple[dict[str, Any], dict[str, np.ndarray], np.ndarray]:
    """The teleoperation loop of ``config`` (``HardwareTeleopConfig``: its channel and sensing)
    with a ``HaptOctSerial`` master and an ``OctArmValves`` slave, paced to the wall clock;
    returns (summary dict, {signal: (T, n)}, times)."""
    stream = sys.stderr if stream is None else stream
    teleop = experiment_config(
        config.experiment,
        config.delay,
        config.duration,
        with_slave=True,
        surface=None,
        channel=config.channel,
        sensing=config.sensing,
    )
    teleop = replace(
        teleop,
        slave_controller=teleop.slave_controller.for_real_time(config.law, config.feedforward),
    )
    model = slave_model(teleop)
    rest = np.concatenate([tendon_lengths(0.0, 0.0, s.length, s.d) for s in model.sections])
    master = HaptOctSerial(
        config.haptoct,
        impedance=teleop.impedance,
        rate=config.haptoct_rate,
        watchdog_ms=config.watchdog_ms,
    )
    valves = OctArmValves(
        config.octarm, rest, teleop.muscles, rate=config.octarm_rate, watchdog_ms=config.watchdog_ms
    )
    with contextlib.ExitStack() as closing:  # the devices, and the bag first
        closing.callback(valves.close)
        closing.callback(master.close)
        builder = DiagramBuilder()
        loop = AddTeleoperation(builder, teleop, master_device=master, slave_valves=valves)
        loggers = {
            name: LogVectorOutput(port, builder, config.log_period)
            for name, port in loop.ports.items()
        }
        loggers["slave_error"] = LogVectorOutput(
            loop.slave.slave_controller.GetOutputPort("error"), builder, config.log_period
        )
        loggers["imu_sequence"] = LogVectorOutput(
            valves.GetOutputPort("imu_sequence"), builder, config.log_period
        )
        recording = recording_from(config.bag, config.foxglove_port)
        closing.enter_context(
            teleoperation_recording(builder, loop.ports, loop.slave.model, recording)
        )
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.set_target_realtime_rate(1.0)
        context = simulator.get_mutable_context()
        waited = wait_for_devices([master, valves], config.wait_timeout, stream)
        with one_blas_thread():
            # The wall-clock pacing starts here, right after the devices answered.
            simulator.Initialize()
            start = time.monotonic()
            t = 0.0
            while t < config.duration - 1e-9:
                t = min(t + 1.0, config.duration)
                simulator.AdvanceTo(t)
                m, s = master.client, valves.client
                _say(
                    stream,
                    f"  hardware: {t:5.1f} / {config.duration:g} s  haptoct {m.state} "
                    f"(rt {1e3 * m.round_trip:.1f} ms)  octarm {s.state} "
                    f"(rt {1e3 * s.round_trip:.1f} ms)",
                )
        wall = time.monotonic() - start
        signals, times = {}, None
        for name, logger in loggers.items():
            log = logger.FindLog(context)
            times = log.sample_times() if times is None else times
            signals[name] = log.data().T
        forces = signals["cable_forces"]
        error = signals["slave_error"]
        summary = {
            "experiment": config.experiment,
            "duration_s": config.duration,
            "wall_time_s": wall,
            "real_time_factor": config.duration / wall,
            "waited_for_devices_s": waited,
            "max_displayed_force_N": float(forces.max()),
            "max_slave_error_m": float(np.abs(error).max()),
            "final_slave_error_m": float(np.abs(error[-1]).max()),
            "master_travel": float(np.ptp(signals["master_configuration"], axis=0).max()),
            "slave_travel_m": float(np.ptp(signals["slave_tendon_lengths"], axis=0).max()),
            "channel": config.channel,
            "sensing": config.sensing,
            "law": config.law,
            "feedforward": config.feedforward,
        }
        summary.update(sensing_summary(signals))
        summary.update(mpc_summary(signals))
        summary.update(_link_summary("haptoct", signals["master_link_status"], master.client))
        summary.update(_link_summary("octarm", signals["slave_link_status"], valves.client))
        return summary, signals, times
