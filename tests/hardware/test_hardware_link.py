"""The drivers and the device firmware over real pseudo-terminals, in one process on a shared
clock (the simulation's time): the handshake, every fault at the wire, the device's watchdog,
and ``HaptOctSerial`` / ``OctArmValves`` reading and commanding the emulated devices."""

import logging
import os
import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from continuum_drake.experiments.teleoperation import experiment_config
from continuum_drake.haptoct import ImpedanceParams
from continuum_drake.hardware.client import DeviceClient
from continuum_drake.hardware.drivers import HaptOctSerial, OctArmValves, link_status_index
from continuum_drake.hardware.emulators import AddHaptOctEmulator, AddOctArmEmulator
from continuum_drake.hardware.endpoint import DeviceEndpoint, FaultSchedule, PtyPort
from continuum_drake.hardware.framing import encode_frame
from continuum_drake.hardware.protocol import (
    DEVICE_HAPTOCT,
    DEVICE_OCTARM,
    FAULT_BAD_COMMAND,
    FAULT_DRIVER,
    FAULT_WATCHDOG,
    HAPTOCT_COMMAND,
    HAPTOCT_STATUS,
    HELLO,
    OCTARM_SETPOINT,
    OCTARM_STATUS,
    PROTOCOL_VERSION,
)
from continuum_drake.kinematics import tendon_lengths
from continuum_drake.teleop import slave_model

ZEROS = [0.0] * 9
PTY_SETTLE = 1e-4
"""A pty hands bytes to the other side through a kernel work queue: a loop that reads at once may
miss them until its next step."""
STATUS = dict(device_time_us=0, counts=[0] * 9, limits=0, loop_rate_hz=2500, forces=ZEROS)


@pytest.fixture
def port(tmp_path):
    port = PtyPort(str(tmp_path / "haptoct"))
    yield port
    port.close()


def exchange(client, endpoint, start, stop, dt=0.002, command=True):
    """Run client and device against each other from ``start`` to ``stop`` [s] (one request and
    one answer per ``dt``); returns the STATUS dicts the client received."""
    statuses = []
    for t in np.arange(start, stop, dt):
        statuses += client.poll(t)
        if command:
            client.command(HAPTOCT_COMMAND, t, slave_error=ZEROS, cable_forces=ZEROS)
        time.sleep(PTY_SETTLE)
        endpoint.poll(t)
        endpoint.answer(t, HAPTOCT_STATUS, **STATUS)
        time.sleep(PTY_SETTLE)
    return statuses


def test_handshake_enables_the_device_and_every_command_is_answered(port):
    endpoint = DeviceEndpoint(port, DEVICE_HAPTOCT, 2500, info=dict(counts_per_turn=2000))
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS)
    statuses = exchange(client, endpoint, 0.0, 0.2)
    assert client.ready and endpoint.enabled
    assert client.info["version"] == PROTOCOL_VERSION and client.info["counts_per_turn"] == 2000
    assert len(statuses) >= 95 and sum(client.errors.as_list()) == 0
    assert client.round_trip == pytest.approx(0.002)


def test_another_device_is_incompatible_and_never_enabled(port):
    endpoint = DeviceEndpoint(port, DEVICE_OCTARM, 500)
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS)
    exchange(client, endpoint, 0.0, 0.1)
    assert client.state == "incompatible" and not endpoint.enabled


def test_a_device_of_another_protocol_version_stays_disabled(port):
    endpoint = DeviceEndpoint(port, DEVICE_HAPTOCT, 2500)
    fd = os.open(port.path, os.O_RDWR | os.O_NOCTTY)
    try:
        os.write(fd, encode_frame(HELLO.code, 1, HELLO.pack(version=PROTOCOL_VERSION + 1)))
        endpoint.poll(0.0)
        assert not endpoint.version_ok and endpoint.safe
    finally:
        os.close(fd)


@pytest.mark.parametrize(
    "fault, counter",
    [
        ("garbage@0.1:0.3", "skipped_bytes"),
        ("corrupt@0.1:0.05", "bad_crc"),
        ("drop@0.1:0.05", "bad_crc"),
    ],
)
def test_bad_bytes_are_counted_and_logged_and_the_link_resynchronises(port, fault, counter, caplog):
    endpoint = DeviceEndpoint(port, DEVICE_HAPTOCT, 2500, schedule=FaultSchedule(fault, seed=2))
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS)
    with caplog.at_level(logging.WARNING, logger="continuum_drake.hardware"):
        exchange(client, endpoint, 0.0, 0.2)
        after = len(exchange(client, endpoint, 0.2, 0.3))
    assert getattr(client.errors, counter) > 0
    assert any("skipped" in r.getMessage() for r in caplog.records)
    assert client.ready and after >= 45  # every request after the fault is answered again


def test_unplug_and_replug_through_the_link_reconnects(port, caplog):
    endpoint = DeviceEndpoint(port, DEVICE_HAPTOCT, 2500, schedule=FaultSchedule("unplug@0.1:0.2"))
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS)
    first_device = port.device
    with caplog.at_level(logging.INFO, logger="continuum_drake.hardware"):
        exchange(client, endpoint, 0.0, 0.15)
        assert client.state == "disconnected" and client.connection.disconnects == 1
        exchange(client, endpoint, 0.15, 0.3)
        assert client.state == "disconnected"  # still unplugged: nothing raised
        exchange(client, endpoint, 0.3, 0.8)
    assert client.ready and endpoint.enabled and client.connection.connects == 2
    assert port.device != first_device or os.path.exists(port.device)
    assert any("lost" in r.getMessage() for r in caplog.records)


def test_a_stalled_device_is_reported_and_recovers(port):
    endpoint = DeviceEndpoint(port, DEVICE_HAPTOCT, 2500, schedule=FaultSchedule("stall@0.1:0.1"))
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS, stall_timeout=0.02)
    exchange(client, endpoint, 0.0, 0.15)
    assert client.stalled and client.errors.stalls == 1
    exchange(client, endpoint, 0.15, 0.3)
    assert not client.stalled and client.ready


def test_the_device_watchdog_trips_without_packets_and_the_pc_re_arms_it(port):
    endpoint = DeviceEndpoint(port, DEVICE_HAPTOCT, 2500, watchdog_ms=100)
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS, watchdog_ms=50)
    exchange(client, endpoint, 0.0, 0.1)
    assert endpoint.enabled and endpoint.watchdog == 0.05  # the PC's ENABLE sets the period
    for t in np.arange(0.1, 0.2, 0.002):  # the PC goes quiet
        endpoint.poll(t)
    assert not endpoint.enabled and endpoint.faults & FAULT_WATCHDOG and endpoint.safe
    statuses = exchange(client, endpoint, 0.2, 0.5)
    assert any(s["faults"] & FAULT_WATCHDOG for s in statuses[:3])  # reported ...
    assert (
        endpoint.enabled and not statuses[-1]["faults"] & FAULT_WATCHDOG
    )  # ... and re-armed by the PC


def _shared_clock():
    holder = {}
    return holder, (lambda: holder["context"].get_time() if "context" in holder else 0.0)


def _emulated_haptoct(port, duration, schedule=None):
    """(builder, emulator, holder, config): experiment 1's emulated HaptOct on ``port``, its
    firmware on the simulation's clock (set ``holder["context"]`` to the root context)."""
    holder, clock = _shared_clock()
    config = experiment_config("max_length", duration=duration)
    builder = DiagramBuilder()
    endpoint = DeviceEndpoint(port, DEVICE_HAPTOCT, config.haptic_rate, schedule=schedule)
    emulator = AddHaptOctEmulator(builder, config, endpoint)
    emulator.firmware.loop.clock = clock
    return builder, emulator, holder, config


def test_haptoct_serial_reads_the_emulated_device_and_its_firmware_renders_the_error(port):
    """One diagram: the emulated HaptOct (moved by experiment 1's operator) and, across the pty,
    the PC's driver sending a constant slave error on one cable."""
    builder, emulator, holder, config = _emulated_haptoct(port, 2.0)
    impedance = ImpedanceParams(C_e=450.0, C_de=0.0)
    driver = builder.AddNamedSystem(
        "haptoct_serial",
        HaptOctSerial(
            port.path, impedance=impedance, rate=500.0, clock=emulator.firmware.loop.clock
        ),
    )
    error = np.zeros(9)
    error[1] = 0.004
    builder.Connect(
        builder.AddSystem(ConstantVectorSource(error)).get_output_port(0),
        driver.GetInputPort("slave_error"),
    )
    builder.Connect(
        builder.AddSystem(ConstantVectorSource(np.zeros(9))).get_output_port(0),
        driver.GetInputPort("cable_forces"),
    )
    simulator = Simulator(builder.Build())
    holder["context"] = context = simulator.get_mutable_context()
    simulator.AdvanceTo(2.0)
    device_context = emulator.haptoct_device.GetMyContextFromRoot(context)
    driver_context = driver.GetMyContextFromRoot(context)
    status = driver.GetOutputPort("link_status").Eval(driver_context)
    assert status[link_status_index("state")] == 2 and status[link_status_index("bad_crc")] == 0
    lengths = driver.GetOutputPort("cable_lengths").Eval(driver_context)
    true_lengths = emulator.haptoct_device.GetOutputPort("cable_lengths").Eval(device_context)
    assert np.abs(lengths - true_lengths).max() < 3e-4  # one 2 ms exchange behind a slow hand
    assert np.abs(lengths - driver.home_lengths).max() > 0.01  # the operator has moved the device
    forces = driver.GetOutputPort("displayed_forces").Eval(driver_context)
    assert forces[1] == pytest.approx(450.0 * 0.004, rel=1e-5)  # float32 on the wire
    q = driver.GetOutputPort("configuration").Eval(driver_context)
    q_true = emulator.haptoct_device.GetOutputPort("configuration").Eval(device_context)
    assert np.abs(q - q_true)[2::3].max() < 5e-4
    driver.close()


def test_firmware_motors_go_off_on_watchdog_and_driver_faults(port):
    builder, emulator, holder, config = _emulated_haptoct(
        port, 1.0, FaultSchedule("driver@0.5:0.1")
    )
    simulator = Simulator(builder.Build())
    holder["context"] = context = simulator.get_mutable_context()
    firmware_context = emulator.firmware.GetMyContextFromRoot(context)
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS)
    error = [0.0] * 9
    error[4] = 0.01

    def run(stop, talk=True):
        while context.get_time() < stop - 1e-9:
            t = context.get_time()
            client.poll(t)
            if talk:
                client.command(HAPTOCT_COMMAND, t, slave_error=error, cable_forces=ZEROS)
            simulator.AdvanceTo(t + 0.002)
        return emulator.firmware.GetOutputPort("cable_forces").Eval(firmware_context)[4]

    assert run(0.45) > 3.0
    assert run(0.55) == 0.0 and client.faults & FAULT_DRIVER and client.errors.device_faults == 1
    assert run(0.8) > 3.0  # the fault cleared: the display ramps back at its rate limit
    assert run(1.0, talk=False) == 0.0 and emulator.firmware.endpoint.faults & FAULT_WATCHDOG


def test_octarm_valves_command_the_emulated_regulators_and_read_the_muscles(port):
    holder, clock = _shared_clock()
    config = experiment_config("unknown_obstacle", duration=1.0)
    model = slave_model(config)
    builder = DiagramBuilder()
    endpoint = DeviceEndpoint(port, DEVICE_OCTARM, 500)
    emulator = AddOctArmEmulator(builder, config, endpoint, time_constant=0.03)
    emulator.regulators.loop.clock = clock
    rest = np.concatenate([tendon_lengths(0.0, 0.0, s.length, s.d) for s in model.sections])
    valves = builder.AddNamedSystem(
        "valves", OctArmValves(port.path, rest, config.muscles, clock=clock)
    )
    setpoint = np.full(9, config.muscles.p_rest)
    setpoint[6] = config.muscles.p_rest * 1.5  # one distal muscle: the section bends
    builder.Connect(
        builder.AddSystem(ConstantVectorSource(setpoint)).get_output_port(0),
        valves.GetInputPort("pressures"),
    )
    simulator = Simulator(builder.Build())
    holder["context"] = context = simulator.get_mutable_context()
    simulator.AdvanceTo(1.0)
    valves_context = valves.GetMyContextFromRoot(context)
    measured = valves.GetOutputPort("measured_pressures").Eval(valves_context)
    assert measured == pytest.approx(setpoint, rel=1e-4)
    lengths = valves.GetOutputPort("tendon_lengths").Eval(valves_context)
    true_lengths = emulator.octarm.GetOutputPort("tendon_lengths").Eval(
        emulator.octarm.GetMyContextFromRoot(context)
    )
    assert np.abs(lengths - true_lengths).max() < 1e-3 and np.abs(lengths - rest).max() > 1e-3
    # Protocol version 2: every STATUS is followed by the IMUs' readings (OCTARM_IMU), which
    # the driver outputs with their count.
    assert valves.GetOutputPort("imu_sequence").Eval(valves_context)[0] > 200
    assert valves.GetOutputPort("status_sequence").Eval(valves_context)[0] > 200
    for port_name, sensor in (("angular_velocity", "gyros"), ("specific_force", "accelerometers")):
        served = emulator.sensors.measurement(sensor).Eval(
            emulator.sensors.channels[sensor].GetMyContextFromRoot(context)
        )
        read = valves.GetOutputPort(port_name).Eval(valves_context)
        assert read.shape == (18,) and np.abs(read - served).max() < 0.2, port_name
    valves.close()


def test_out_of_range_set_points_are_ignored_and_flagged(port):
    endpoint = DeviceEndpoint(port, DEVICE_OCTARM, 500)
    client = DeviceClient(port.path, "octarm", OCTARM_STATUS)
    builder = DiagramBuilder()
    config = experiment_config("unknown_obstacle", duration=1.0)
    holder, clock = _shared_clock()
    emulator = AddOctArmEmulator(builder, config, endpoint)
    emulator.regulators.loop.clock = clock
    simulator = Simulator(builder.Build())
    holder["context"] = context = simulator.get_mutable_context()
    seen = []
    for k in range(100):
        t = context.get_time()
        seen += client.poll(t)
        bad = k == 60
        client.command(OCTARM_SETPOINT, t, pressures=[float("nan") if bad else 1e4] * 9)
        simulator.AdvanceTo(t + 0.002)
    assert any(s["faults"] & FAULT_BAD_COMMAND for s in seen)
    assert not seen[-1]["faults"] & FAULT_BAD_COMMAND
    assert np.all(
        np.isfinite(
            emulator.regulators.GetOutputPort("pressures").Eval(
                emulator.regulators.GetMyContextFromRoot(context)
            )
        )
    )


def test_drivers_reject_non_finite_inputs_naming_the_port(port):
    driver = HaptOctSerial(port.path)
    context = driver.CreateDefaultContext()
    driver.GetInputPort("slave_error").FixValue(context, np.full(9, np.nan))
    driver.GetInputPort("cable_forces").FixValue(context, np.zeros(9))
    simulator = Simulator(driver, context)
    with pytest.raises(ValueError, match="'slave_error' is not finite"):
        simulator.AdvanceTo(0.01)
    with pytest.raises(ValueError, match="pretension"):
        HaptOctSerial(port.path, impedance=ImpedanceParams(pretension=1.0))
    with pytest.raises(ValueError, match="rest_lengths"):
        OctArmValves(port.path, [0.1, 0.2])


def test_a_commanded_extra_force_is_added_once_not_accumulated(port):
    """The wave and model-mediated channels add forces to the on-board impedance: 2 N on one cable
    with no slave error is displayed as 2 N."""
    builder, emulator, holder, config = _emulated_haptoct(port, 1.0)
    simulator = Simulator(builder.Build())
    holder["context"] = context = simulator.get_mutable_context()
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS)
    extra = [0.0] * 9
    extra[7] = 2.0
    while context.get_time() < 0.5:
        t = context.get_time()
        client.poll(t)
        client.command(HAPTOCT_COMMAND, t, slave_error=ZEROS, cable_forces=extra)
        simulator.AdvanceTo(t + 0.002)
    forces = emulator.firmware.GetOutputPort("cable_forces").Eval(
        emulator.firmware.GetMyContextFromRoot(context)
    )
    assert forces[7] == pytest.approx(2.0) and forces[6] == 0.0


def test_the_impedance_sent_in_the_handshake_is_applied_before_the_run(port):
    import threading

    config = experiment_config("max_length", duration=1.0)
    builder = DiagramBuilder()
    endpoint = DeviceEndpoint(port, DEVICE_HAPTOCT, config.haptic_rate)
    emulator = AddHaptOctEmulator(builder, config, endpoint)
    context = builder.Build().CreateDefaultContext()
    firmware = emulator.firmware
    served = threading.Thread(
        target=firmware.serve_until_enabled, args=(firmware.GetMyContextFromRoot(context), 10.0)
    )
    served.start()
    driver = HaptOctSerial(port.path, impedance=config.impedance)
    deadline = time.monotonic() + 10.0
    while not driver.client.ready and time.monotonic() < deadline:
        driver.client.poll(time.monotonic())
        time.sleep(0.002)
    served.join(timeout=10.0)
    assert driver.client.ready and not served.is_alive()
    assert firmware.impedance.l_max == pytest.approx(
        config.impedance.l_max
    )  # experiment 1's 13 cm, not 20
    assert firmware.impedance.C_max == config.impedance.C_max
    driver.close()


def test_a_device_that_stops_reading_never_blocks_the_pc(port):
    from continuum_drake.hardware.client import SerialConnection

    link = SerialConnection(port.path)
    assert link.open_if_due(0.0)
    frame = encode_frame(
        HAPTOCT_COMMAND.code, 1, HAPTOCT_COMMAND.pack(slave_error=ZEROS, cable_forces=ZEROS)
    )
    start = time.monotonic()
    results = [link.write(frame) for _ in range(2000)]  # 158 kB into a pty nobody reads
    assert time.monotonic() - start < 2.0
    assert not all(results) and link.write_errors > 0 and link.connected
    link.close()


def test_a_stalled_device_serial_side_still_trips_its_watchdog(port):
    endpoint = DeviceEndpoint(port, DEVICE_HAPTOCT, 2500, schedule=FaultSchedule("stall@0.1:0.3"))
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS)
    exchange(client, endpoint, 0.0, 0.3)
    assert endpoint.tripped and endpoint.safe


def test_a_status_with_non_finite_values_is_dropped_and_counted(port):
    client = DeviceClient(port.path, "haptoct", HAPTOCT_STATUS)
    client.poll(0.0)  # opens the port
    bad = dict(STATUS, forces=[float("nan")] + ZEROS[1:], faults=0, echo_seq=0)
    os.write(port.master, encode_frame(HAPTOCT_STATUS.code, 1, HAPTOCT_STATUS.pack(**bad)))
    statuses = []
    for _ in range(1000):  # a loaded machine's pty may take a while to hand the bytes over
        time.sleep(PTY_SETTLE)
        statuses += client.poll(0.01)
        if client.errors.protocol_errors:
            break
    assert statuses == [] and client.errors.protocol_errors == 1


def test_driver_timing_settings_are_checked(port):
    with pytest.raises(ValueError, match="watchdog_ms"):
        HaptOctSerial(port.path, rate=10.0, watchdog_ms=100)
    with pytest.raises(ValueError, match="stall_timeout"):
        OctArmValves(port.path, np.full(9, 0.3), rate=50.0, watchdog_ms=200, stall_timeout=0.03)
