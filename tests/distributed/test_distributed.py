"""The master and the slave as separate real-time processes over LCM on loopback (a unique port
and session per test): experiment 3 across the emulated 0.1 s link, kill and restart of either
side, and garbage and foreign-key messages on both channels during a run."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from realtime import skip_unless_kept_time

from continuum_drake.distributed import COMMAND, FEEDBACK, MessageVerifier, make_message, wall_clock

pytestmark = pytest.mark.slow

KEY = "the shared key of the distributed tests"


class Session:
    """A unique LCM port and session id, the key in the environment, and the processes started."""

    counter = 0

    def __init__(self, tmp_path):
        Session.counter += 1
        self.port = 21000 + (os.getpid() * 7 + Session.counter * 13) % 20000
        self.url = f"udpm://239.255.76.67:{self.port}?ttl=0"
        self.session = os.getpid() * 100 + Session.counter
        self.tmp = tmp_path
        self.env = dict(os.environ, CONTINUUM_DRAKE_KEY=KEY, PYTHONUNBUFFERED="1")
        self.processes = []

    def start(self, side, name, duration, *extra):
        args = [
            sys.executable,
            "-m",
            "continuum_drake.tools.cli",
            side,
            "--experiment",
            "unknown_obstacle",
            "--delay",
            "0.1",
            "--duration",
            str(duration),
            "--lcm-url",
            self.url,
            "--session",
            str(self.session),
            "--summary",
            str(self.tmp / f"{name}.json"),
            "--log",
            str(self.tmp / f"{name}.npz"),
            *extra,
        ]
        with open(self.tmp / f"{name}.err", "w") as err:
            process = subprocess.Popen(args, env=self.env, stdout=subprocess.DEVNULL, stderr=err)
        self.processes.append(process)
        return process

    def finish(self, process, timeout=120):
        try:
            status = process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            raise
        return status

    def summary(self, name):
        err = (self.tmp / f"{name}.err").read_text()
        assert (self.tmp / f"{name}.json").exists(), err[-2000:]
        return json.loads((self.tmp / f"{name}.json").read_text())

    def log(self, name):
        return dict(np.load(self.tmp / f"{name}.npz"))

    def close(self):
        for process in self.processes:
            if process.poll() is None:
                process.kill()
                process.wait()


@pytest.fixture
def session(tmp_path):
    s = Session(tmp_path)
    yield s
    s.close()


def test_experiment_3_across_two_processes_feels_the_obstacle(session):
    # The master first (the order does not matter), spinning to its ticks (--pacing spin).
    master = session.start("master", "master", 20, "--pacing", "spin")
    time.sleep(1.0)
    slave = session.start("slave", "slave", 21)
    assert session.finish(master) == 0
    assert session.finish(slave) == 0
    m, s = session.summary("master"), session.summary("slave")
    assert m["finite"] and s["finite"]
    assert m["messages_rejected"] == 0 and s["messages_rejected"] == 0
    assert m["peer_starts"] == 1 and s["peer_starts"] == 1
    skip_unless_kept_time(master=m, slave=s)
    assert m["obstacle_direction_error_deg"] <= 15.0
    assert m["contact_force_fraction"] >= 0.7
    assert s["max_contact_force_N"] > 1.0
    assert m["messages_accepted"] > 400 and s["messages_accepted"] > 400  # 26 Hz for 20 s
    assert m["ticks"] >= 20 * 2500 and m["real_time_factor"] == pytest.approx(1.0, abs=0.05)
    for key in (
        "tick_lateness_p50_ms",
        "tick_lateness_p99_ms",
        "transport_latency_p50_ms",
        "transport_latency_p99_ms",
    ):
        assert 0.0 <= m[key] < 1000.0 and 0.0 <= s[key] < 1000.0


def test_each_program_records_its_side_and_the_slave_serves_it_live(session):
    """--bag on both programs and --foxglove on the slave: each bag holds its side's topics (read
    back by rosbags), and a Foxglove client decodes the slave's robot while it runs."""
    from bag_readers import read_with_rosbags

    from continuum_drake.tools.foxglove_probe import free_port, receive_when_up

    port = free_port()
    bags = {side: session.tmp / f"{side}_bag" for side in ("master", "slave")}
    master = session.start("master", "master", 6, "--bag", str(bags["master"]))
    time.sleep(1.0)
    slave = session.start("slave", "slave", 7, "--bag", str(bags["slave"]), "--foxglove", str(port))
    channels, received = receive_when_up(f"ws://127.0.0.1:{port}", 60, 2, slave)
    assert session.finish(master) == 0
    assert session.finish(slave) == 0
    assert {"/joint_states", "/tf", "/robot_description"} <= set(channels)
    assert all(received.get(t) for t in ("/joint_states", "/tf", "/robot_description"))
    master_bag, _ = read_with_rosbags(str(bags["master"]))
    slave_bag, _ = read_with_rosbags(str(bags["slave"]))
    assert "/master/cables" in master_bag and "/joint_states" not in master_bag
    assert {"/joint_states", "/tf", "/robot_description", "/signals/pressures"} <= set(slave_bag)
    assert len(slave_bag["/joint_states"]) >= 5 * 100  # 100 Hz over the run


def test_a_killed_slave_fades_the_master_out_and_a_new_one_is_taken_up(session):
    master = session.start("master", "master", 22)
    first = session.start("slave", "slave_a", 60)
    time.sleep(9.0)
    first.send_signal(signal.SIGKILL)
    first.wait()
    time.sleep(3.0)
    session.start("slave", "slave_b", 60)
    assert session.finish(master) == 0
    m = session.summary("master")
    assert m["peer_starts"] == 2
    log = session.log("master")
    t, forces, stale = log["times"], log["cable_forces"], log["feedback_watchdog"][:, 0] > 0.5
    # Stale for longer than the fade (0.5 s): nothing is displayed.
    faded = np.array([stale[max(0, k - 60) : k + 1].all() for k in range(len(t))])
    assert np.abs(forces[faded]).max(initial=0.0) == 0.0
    assert (
        forces <= log["impedance_forces"] + 1e-12
    ).all()  # the watchdog only ever takes force away
    skip_unless_kept_time(master=m)
    assert m["feedback_stale_s"] > 1.0 and faded.any()
    # The forces came back after the new slave answered, no faster than the fade-in allows.
    last_stale = t[stale].max()
    assert forces[t > last_stale + 1.0].max() > 0.01


def test_a_killed_master_leaves_the_slave_at_rest_until_a_new_master_comes(session):
    slave = session.start("slave", "slave", 24)
    first = session.start("master", "master_a", 60)
    time.sleep(10.0)  # the distal section is sweeping by now
    first.send_signal(signal.SIGKILL)
    first.wait()
    time.sleep(5.0)  # watchdog (0.6 s), hold (2 s), then return to rest
    second = session.start("master", "master_b", 14)  # outlasts the slave
    assert session.finish(second) == 0
    assert session.finish(slave) == 0
    s = session.summary("slave")
    assert s["peer_starts"] == 2 and s["finite"]
    skip_unless_kept_time(slave=s)
    assert s["watchdog_s"] > 2.0
    log = session.log("slave")
    t, held, watchdog = log["times"], log["held_command"], log["watchdog"][:, 0] > 0.5
    rest = held[0]
    tripped = t[watchdog & (t > 3.0)]
    assert tripped.size
    trip = tripped.min()
    during = (
        t > trip + 2.0 + 0.6 + 0.2
    ) & watchdog  # held 2 s (rest_timeout), then at most 0.6 rad at 2 rad/s
    assert during.any()
    np.testing.assert_allclose(held[during], np.broadcast_to(rest, held[during].shape), atol=1e-9)
    bends = held.reshape(len(t), 3, 3)[:, :, :2]
    ramp = (t > trip) & (t < trip + 3.5)
    assert (
        np.abs(np.diff(bends[ramp], axis=0)).max() <= 2.0 * 0.01 + 2.0 / 250 + 1e-9
    )  # re-engagement rate
    # The new master's commands are followed again: the watchdog clears.
    assert not watchdog[-50:].any()


def _inject(url, session_id, stop, captured):
    """Publish foreign traffic on both channels until ``stop``: each kind of bad message, and
    replays of real messages captured from the run."""
    lcm = DrakeLcm(url)
    for spec in (COMMAND, FEEDBACK):  # keep the real programs' messages (they verify), not our own
        verifier = MessageVerifier(spec, session_id, KEY.encode())
        lcm.Subscribe(
            channel=spec.channel,
            handler=lambda raw, v=verifier, c=spec.channel: (
                captured.setdefault(c, []).append(raw)
                if v.check(raw, wall_clock()) is not None
                else None
            ),
        )
    foreign_key = b"not the shared key of this session"
    feedback = {
        "error": np.full(9, 0.05),
        "configuration": np.zeros(9),
        "contact_force": [50.0],
        "watchdog": [0.0],
        "model": np.zeros(9),
    }
    rng = np.random.default_rng(0)
    sequence = 10**9
    while not stop.is_set():
        now, sequence = wall_clock(), sequence + 1
        bad_command = {"command": np.tile([0.9, -0.9, 0.3], 3)}  # would bend every section hard
        for spec, values in ((COMMAND, bad_command), (FEEDBACK, feedback)):
            good_size = spec.size
            for raw in (
                make_message(
                    spec, values, session_id, 42, sequence, now, foreign_key
                ).encode(),  # foreign key
                make_message(
                    spec, values, session_id, 42, sequence, now, None
                ).encode(),  # unsigned
                make_message(
                    spec, values, session_id + 1, 42, sequence, now, KEY.encode()
                ).encode(),  # session
                rng.bytes(good_size),  # garbage of the right size
                rng.bytes(int(rng.integers(1, good_size))),  # truncated
                rng.bytes(good_size + 100),  # oversized
            ):
                lcm.Publish(channel=spec.channel, buffer=raw)
            for raw in captured.get(spec.channel, [])[-3:-1]:  # real messages again: replays
                lcm.Publish(channel=spec.channel, buffer=raw)
        deadline = time.monotonic() + 0.01  # 100 rounds a second of foreign messages
        while time.monotonic() < deadline:
            lcm.HandleSubscriptions(5)


def test_garbage_and_foreign_messages_are_rejected_and_never_move_the_slave(session):
    slave = session.start("slave", "slave", 21)
    master = session.start("master", "master", 20)
    stop, captured = threading.Event(), {}
    injector = threading.Thread(
        target=_inject, args=(session.url, session.session, stop, captured), daemon=True
    )
    injector.start()
    try:
        assert session.finish(master) == 0
        assert session.finish(slave) == 0
    finally:
        stop.set()
        injector.join(10)
    m, s = session.summary("master"), session.summary("slave")
    for summary in (m, s):
        rejected = summary["rejected_by_reason"]
        for reason in ("mac", "session", "truncated", "oversized", "malformed"):
            assert rejected[reason] >= 1, (summary["side"], reason, rejected)
        assert rejected["replayed"] + rejected["out_of_order"] >= 1, (summary["side"], rejected)
        assert summary["peer_starts"] == 1  # no foreign sender was ever accepted
    held = session.log("slave")["held_command"].reshape(-1, 3, 3)
    assert (
        np.abs(held[:, :2, :2]).max() < 0.05
    )  # only the distal section moves (the operator's sweep)
    assert m["max_cable_force_N"] < 2.0  # the forged 50 N contact feedback was never displayed
    skip_unless_kept_time(master=m, slave=s)
    assert m["obstacle_direction_error_deg"] <= 15.0 and m["contact_force_fraction"] >= 0.7


def test_model_mediated_across_two_processes_renders_the_slave_model(session):
    """``--channel model_mediated``: the slave sends its environment model over LCM and the
    master renders it locally, at 0.5 s one-way delay."""
    master = session.start("master", "master", 20, "--channel", "model_mediated", "--delay", "0.5")
    slave = session.start("slave", "slave", 21, "--channel", "model_mediated", "--delay", "0.5")
    assert session.finish(master) == 0 and session.finish(slave) == 0
    m = session.summary("master")
    assert m["finite"] and m["messages_rejected"] == 0
    assert m["max_model_force_N"] > 0.5  # rendered, even where the watchdog faded it (late)
    skip_unless_kept_time(master=m, slave=session.summary("slave"))
    assert m["max_cable_force_N"] > 1.0  # a wall felt as a wall, not 0.18 N spikes
    # In process, the same 20 s give 2.4 degrees and 0.99 (14 s: 36 degrees, before the second
    # sweep).
    assert m["obstacle_direction_error_deg"] <= 10.0 and m["contact_force_fraction"] >= 0.7
    log = session.log("master")
    assert log["environment_model"][:, 0].max() == 1.0  # a valid model arrived ...
    assert log["rendered_model"][:, 0].max() > 0.5  # ... and was rendered


def test_the_slave_program_runs_mpc_with_its_deadline_at_the_controller_period(session):
    """``slave --law mpc``: the predictive controller runs in the real-time slave program with
    its deadline at 1/250 s; a late or failed solve falls back to the PD's pressures. The
    summary reports how often and the solve times; on a machine that kept time most updates
    are the MPC's own."""
    master = session.start("master", "master", 8)
    slave = session.start("slave", "slave", 9, "--law", "mpc")
    assert session.finish(master) == 0 and session.finish(slave) == 0
    s = session.summary("slave")
    assert s["finite"] and s["law"] == "mpc" and s["messages_rejected"] == 0
    assert 0.0 <= s["mpc_fallback_fraction"] <= 1.0 and s["mpc_solve_ms_p99"] > 0.0
    log = session.log("slave")
    assert np.all(log["pressures"] >= 0.0)
    skip_unless_kept_time(master=session.summary("master"), slave=s)
    assert s["mpc_fallback_fraction"] < 0.5


def test_the_wave_channel_is_not_offered_across_processes():
    from continuum_drake.experiments.distributed import DistributedConfig

    with pytest.raises(ValueError, match="channel must be one of"):
        DistributedConfig(channel="wave")


def test_a_clock_skew_is_measured_and_one_beyond_the_watchdog_margin_refused(session):
    """The slave's clock emulated 0.2 s ahead: both programs run and report the offset from their
    round trips. 0.8 s ahead, beyond the 0.5 s margin: both refuse (exit 4, with a summary);
    the first to measure it answers a second longer, so that the other measures it too."""
    slave = session.start("slave", "near_slave", 2, "--clock-offset", "0.2")
    master = session.start("master", "near_master", 2)
    assert session.finish(master) == 0 and session.finish(slave) == 0
    m, s = session.summary("near_master"), session.summary("near_slave")
    assert m["clock_offset_ms"] == pytest.approx(200.0, abs=m["clock_offset_bound_ms"] + 1.0)
    assert s["clock_offset_ms"] == pytest.approx(-200.0, abs=s["clock_offset_bound_ms"] + 1.0)
    assert m["clock_offset_samples"] > 20 and m["clock_offset_within_margin"]
    assert m["messages_rejected"] == 0 and m["finite"] and s["finite"]

    wait = ("--wait-timeout", "60")  # both refuse long before: the wait never runs out
    slave = session.start("slave", "far_slave", 2, "--clock-offset", "0.8", *wait)
    master = session.start("master", "far_master", 2, *wait)
    assert session.finish(master) == 4 and session.finish(slave) == 4
    for name, sign in (("far_master", 1), ("far_slave", -1)):
        summary = session.summary(name)
        assert summary["outcome"] == "clock_skew"
        assert summary["clock_offset_ms"] == pytest.approx(sign * 800.0, abs=20.0)
        assert "watchdog's margin" in (session.tmp / f"{name}.err").read_text()
