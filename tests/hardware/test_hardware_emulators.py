"""End to end, in separate processes: ``continuum-drake emulate haptoct`` and ``emulate octarm``
each serve a pty, and ``continuum-drake hardware`` teleoperates the emulated OctArm in
experiment 3 with the emulated HaptOct through the real serial code; then the same with faults
injected at the HaptOct's wire."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from realtime import skip_unless_kept_time

pytestmark = pytest.mark.slow

CLI = [sys.executable, "-m", "continuum_drake.tools.cli"]


def start_emulator(device, tmp_path, *options):
    process = subprocess.Popen(
        CLI + ["emulate", device, "--summary", str(tmp_path / f"{device}.json"), *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    path = process.stdout.readline().strip()
    assert os.path.exists(path) and os.isatty(
        os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    ), path
    return process, path


def run_loop(tmp_path, haptoct_options=(), duration=5.0, pc_options=()):
    haptoct, haptoct_path = start_emulator(
        "haptoct", tmp_path, "--duration", str(duration + 3), *haptoct_options
    )
    octarm, octarm_path = start_emulator("octarm", tmp_path, "--duration", str(duration + 3))
    try:
        pc = subprocess.run(
            CLI
            + [
                "hardware",
                "--haptoct",
                haptoct_path,
                "--octarm",
                octarm_path,
                "--duration",
                str(duration),
                "--summary",
                str(tmp_path / "pc.json"),
                "--log",
                str(tmp_path / "pc.npz"),
                *pc_options,
            ],
            capture_output=True,
            text=True,
            timeout=duration + 60,
        )
        for process in (haptoct, octarm):
            process.wait(timeout=duration + 30)
    finally:
        for process in (haptoct, octarm):
            if process.poll() is None:
                process.kill()
                process.wait()
    assert pc.returncode == 0, pc.stderr[-3000:]
    assert haptoct.returncode == 0 and octarm.returncode == 0
    summaries = {
        name: json.loads((tmp_path / f"{name}.json").read_text())
        for name in ("pc", "haptoct", "octarm")
    }
    return summaries, np.load(tmp_path / "pc.npz"), pc.stderr


def test_experiment_3_through_two_emulated_devices_on_ptys(tmp_path):
    summaries, log, _ = run_loop(tmp_path)
    pc, haptoct, octarm = summaries["pc"], summaries["haptoct"], summaries["octarm"]
    # The links carried every request: no error of any kind, a round trip of a few ms.
    for device in ("haptoct", "octarm"):
        assert pc[f"{device}_ready_fraction"] > 0.97
        for name in (
            "bad_crc",
            "bad_length",
            "skipped_bytes",
            "lost_frames",
            "disconnects",
            "protocol_errors",
        ):
            assert pc[f"{device}_{name}"] == 0, name
    assert np.all(np.isfinite(log["slave_error"]))
    # (the regulators' loop runs at 500 Hz, the HaptOct's at 2.5 kHz: only the latter's rate counts)
    skip_unless_kept_time(
        pc=pc, haptoct=haptoct, octarm={"real_time_factor": octarm["real_time_factor"]}
    )
    assert pc["haptoct_round_trip_ms_p50"] < 10 and pc["octarm_round_trip_ms_p50"] < 20
    # The operator's sweep moved the master, the slave followed, and it met the surface,
    # which the operator felt through the device's on-board display.
    assert pc["master_travel"] > 0.3 and pc["slave_travel_m"] > 0.005
    assert octarm["max_contact_force_N"] > 0.1
    assert pc["max_displayed_force_N"] > 1.0 and haptoct["max_cable_force_N"] > 1.0
    error = log["slave_error"]
    assert np.abs(error[len(error) // 2 :]).max() < 0.05  # tendon-length error [m]


def test_model_mediated_teleoperation_runs_on_a_real_octarms_sensors(tmp_path):
    """``hardware --channel model_mediated --sensing estimated``: the PC estimates the arm's
    state and contact from the regulators' STATUS and OCTARM_IMU frames alone (the emulated
    arm's encoders, pressures and IMUs), and the master renders the environment model."""
    options = ("--channel", "model_mediated", "--sensing", "estimated")
    summaries, log, _ = run_loop(tmp_path, duration=8.0, pc_options=options)
    pc, octarm = summaries["pc"], summaries["octarm"]
    assert pc["channel"] == "model_mediated" and pc["sensing"] == "estimated"
    assert pc["octarm_protocol_errors"] == 0 and pc["imu_readings"] > 200
    assert np.all(np.isfinite(log["estimated_state"])) and np.all(np.isfinite(log["slave_error"]))
    # The emulated arm met its surface; the contact estimator saw it, and the master felt the
    # model built from it (also when the PC falls behind the wall clock, as on 2 busy cores).
    assert octarm["max_contact_force_N"] > 0.1
    assert pc["max_estimated_contact_moment"] > 0.1
    assert pc["environment_model_valid_fraction"] > 0.05 and pc["max_displayed_force_N"] > 0.5
    skip_unless_kept_time(pc=pc, octarm={"real_time_factor": octarm["real_time_factor"]})


def test_faults_at_the_haptoct_wire_are_reported_and_survived(tmp_path):
    link = str(tmp_path / "haptoct")
    faults = "unplug@1:0.4,garbage@2.5:0.2,corrupt@3:0.2,stall@3.5:0.2,driver@4:0.3"
    summaries, log, stderr = run_loop(tmp_path, ("--link", link, "--faults", faults), duration=6.0)
    pc = summaries["pc"]
    assert pc["haptoct_disconnects"] >= 1 and pc["haptoct_stalls"] >= 1
    assert pc["haptoct_skipped_bytes"] >= 200 and pc["haptoct_bad_crc"] >= 1
    assert pc["haptoct_device_faults"] >= 1
    assert 0.7 < pc["haptoct_ready_fraction"] < 0.97  # down while unplugged, back afterwards
    status = log["master_link_status"]
    assert status[-1, 0] == 2  # ready at the end
    lines = stderr.splitlines()
    assert any("lost" in line for line in lines), stderr[-3000:]
    assert any("device flags" in line and "'driver'" in line for line in lines), stderr[-3000:]
    # During the driver fault the device displays nothing.
    times = log["times"]
    forces = log["cable_forces"]
    during = (times > 4.1) & (times < 4.25)
    assert during.any() and np.abs(forces[during]).max() == 0.0


def test_an_emulator_nobody_enables_times_out_with_status_3(tmp_path):
    process, _ = start_emulator("octarm", tmp_path, "--wait-timeout", "0.5")
    _, err = process.communicate(timeout=60)
    assert process.returncode == 3 and "no PC enabled the device" in err


def test_the_pc_program_names_a_missing_device(tmp_path):
    result = subprocess.run(
        CLI
        + [
            "hardware",
            "--haptoct",
            str(tmp_path / "none"),
            "--octarm",
            str(tmp_path / "x"),
            "--wait-timeout",
            "0.5",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 3 and str(tmp_path / "none") in result.stderr


def lcm_url():
    return f"udpm://239.255.76.67:{23000 + (os.getpid() * 11) % 20000}?ttl=0"


def test_the_master_program_runs_an_emulated_haptoct_over_serial(tmp_path):
    """``continuum-drake master --haptoct PTY``: the real serial code on the master's side of
    the LCM session, the simulated OctArm on the other."""
    haptoct, path = start_emulator("haptoct", tmp_path, "--duration", "20")
    env = dict(os.environ, CONTINUUM_DRAKE_KEY="the shared key of the hardware tests")
    common = ["--lcm-url", lcm_url(), "--session", str(os.getpid()), "--delay", "0.1"]
    slave = subprocess.Popen(
        CLI + ["slave", *common, "--duration", "7", "--summary", str(tmp_path / "slave.json")],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        master = subprocess.run(
            CLI
            + [
                "master",
                *common,
                "--haptoct",
                path,
                "--duration",
                "6",
                "--summary",
                str(tmp_path / "master.json"),
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        slave.wait(timeout=60)
    finally:
        for process in (slave, haptoct):
            if process.poll() is None:
                process.kill()
                process.wait()
    assert master.returncode == 0, master.stderr[-3000:]
    m = json.loads((tmp_path / "master.json").read_text())
    s = json.loads((tmp_path / "slave.json").read_text())
    assert m["finite"] and s["finite"] and m["messages_rejected"] == 0
    skip_unless_kept_time(master=m, slave=s)
    assert (
        m["max_cable_force_N"] > 1.0 and m["feedback_stale_s"] == 0.0
    )  # the device displayed the contact
    assert (
        s["final_distance_from_rest"] > 0.1 and s["max_contact_force_N"] > 0.1
    )  # the slave followed the sweep


def test_the_link_never_touches_a_path_the_emulator_did_not_create(tmp_path):
    from continuum_drake.hardware import PtyPort

    existing = tmp_path / "device"
    existing.write_text("a user's file")
    (tmp_path / "device.new").write_text("another file")
    with pytest.raises(ValueError, match="exists already"):
        PtyPort(str(existing))
    assert existing.read_text() == "a user's file" and (tmp_path / "device.new").exists()
    with pytest.raises(ValueError, match="folder .* does not exist"):
        PtyPort(str(tmp_path / "missing" / "device"))
    link = tmp_path / "ours"
    port = PtyPort(str(link))
    assert os.path.islink(link) and os.readlink(link) == port.device
    port.unplug()
    assert not os.path.lexists(link)
    port.replug()
    assert os.readlink(link) == port.device
    os.unlink(link)
    link.write_text("replaced by someone else")
    port.close()  # not ours any more: left alone
    assert link.read_text() == "replaced by someone else"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["device", "device.new", "ours"]


def test_sigterm_while_waiting_removes_the_link(tmp_path):
    import signal
    import time

    link = tmp_path / "haptoct"
    process, path = start_emulator("haptoct", tmp_path, "--link", str(link), "--wait-timeout", "30")
    assert path == str(link) and os.path.islink(link)
    time.sleep(0.5)
    process.send_signal(signal.SIGTERM)
    process.communicate(timeout=30)
    assert process.returncode == 128 + signal.SIGTERM
    assert not os.path.lexists(link)


def test_a_link_into_a_missing_folder_is_an_error_naming_it(tmp_path):
    result = subprocess.run(
        CLI + ["emulate", "octarm", "--link", str(tmp_path / "no" / "such" / "link")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2 and "link" in result.stderr and "Traceback" not in result.stderr


def test_the_slave_program_runs_model_mediation_on_an_emulated_octarm_over_serial(tmp_path):
    """``continuum-drake slave --octarm PTY --sensing estimated``: model-mediated teleoperation
    across two processes over LCM, the slave program estimating a real OctArm's state and
    contact from its serial readings (the emulated arm, a third process), the master rendering
    the model it sends."""
    octarm, path = start_emulator("octarm", tmp_path, "--duration", "20")
    env = dict(os.environ, CONTINUUM_DRAKE_KEY="the shared key of the hardware tests")
    common = ["--lcm-url", lcm_url(), "--session", str(os.getpid()), "--delay", "0.5"]
    common += ["--channel", "model_mediated"]
    slave = subprocess.Popen(
        CLI
        + ["slave", *common, "--octarm", path, "--sensing", "estimated", "--duration", "11"]
        + ["--summary", str(tmp_path / "slave.json")],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        master = subprocess.run(
            CLI
            + ["master", *common, "--duration", "10", "--summary", str(tmp_path / "master.json")],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        _, slave_err = slave.communicate(timeout=60)
    finally:
        for process in (slave, octarm):
            if process.poll() is None:
                process.kill()
                process.wait()
    assert master.returncode == 0, master.stderr[-3000:]
    assert slave.returncode == 0, slave_err[-3000:]
    m = json.loads((tmp_path / "master.json").read_text())
    s = json.loads((tmp_path / "slave.json").read_text())
    assert m["finite"] and s["finite"] and m["messages_rejected"] == 0
    assert s["octarm"] == path and s["sensing"] == "estimated" and s["imu_readings"] > 200
    # These hold even when the programs fall behind the wall clock (on 2 busy cores they do).
    assert s["final_distance_from_rest"] > 0.1  # the arm followed the sweep
    assert s["max_estimated_contact_moment"] > 0.1  # and its contact was estimated
    # and the master rendered the model it received (before its feedback watchdog, which fades
    # what it displays whenever the feedback comes late, as it does on a machine behind time).
    assert s["environment_model_valid_fraction"] > 0.05 and m["max_model_force_N"] > 0.5
    skip_unless_kept_time(master=m, slave=s)
    assert m["max_cable_force_N"] > 0.5
