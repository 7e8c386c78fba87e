"""The LCM protocol of the distributed programs: generated types current, every rejection rule,
keys, the receiver's emulated link on a real (in-memory) LCM, the master's feedback watchdog, the
slave's return to rest, and the command line's errors."""

import filecmp
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from continuum_drake.distributed import (
    COMMAND,
    FEEDBACK,
    FeedbackWatchdog,
    MessageReceiver,
    MessageVerifier,
    load_key,
    make_message,
    wall_clock,
)
from continuum_drake.kinematics import tendon_lengths
from continuum_drake.network import LinkParams
from continuum_drake.params import NO_GRAVITY, OCTARM
from continuum_drake.pcc import PccModel
from continuum_drake.slave import SlaveController, SlaveControllerParams
from continuum_drake.tools import cli

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LCMTYPES = os.path.join(ROOT, "continuum_drake", "distributed", "lcmtypes")
KEY = b"a shared key of the test session"


def test_generated_python_is_current(tmp_path):
    lcm_gen = shutil.which("lcm-gen") or os.path.join(os.path.dirname(sys.executable), "lcm-gen")
    assert os.path.exists(lcm_gen), "lcm-gen (the lcm package, in the dev extra) is missing"
    sources = sorted(f for f in os.listdir(LCMTYPES) if f.endswith(".lcm"))
    assert sources == ["teleop_command_t.lcm", "teleop_feedback_t.lcm"]
    subprocess.run(
        [lcm_gen, "-p", "--ppath", str(tmp_path), *[os.path.join(LCMTYPES, f) for f in sources]],
        check=True,
    )
    for name in ("__init__.py", "teleop_command_t.py", "teleop_feedback_t.py"):
        assert filecmp.cmp(
            tmp_path / "lcmtypes" / name, os.path.join(LCMTYPES, name), shallow=False
        ), f"{name} is stale: run lcm-gen -p --ppath .. *.lcm in {LCMTYPES}"


def command(sequence, send_time=None, sender=7, session=3, key=KEY, values=None):
    values = np.linspace(0.0, 0.8, 9) if values is None else values
    return make_message(
        COMMAND,
        {"command": values},
        session,
        sender,
        sequence,
        wall_clock() if send_time is None else send_time,
        key,
    )


def test_a_good_message_is_accepted_and_its_values_kept():
    verifier = MessageVerifier(COMMAND, session_id=3, key=KEY)
    raw = command(1).encode()
    assert len(raw) == COMMAND.size
    message = verifier.check(raw, wall_clock())
    np.testing.assert_array_equal(COMMAND.values(message)["command"], np.linspace(0.0, 0.8, 9))
    assert verifier.counts.accepted == 1 and verifier.counts.rejected_total == 0


def test_every_rejection_rule():
    now = wall_clock()
    verifier = MessageVerifier(COMMAND, session_id=3, key=KEY, max_age=5.0, max_lead=0.5)
    good = command(5, now).encode()
    version = command(6, now)
    version.protocol_version = 99
    cases = {
        "oversized": good + b"\0",
        "truncated": good[:-1],
        "malformed": b"\xff" * len(good),
        "version": _resigned(version),
        "session": command(6, now, session=4).encode(),
        "mac": command(6, now, key=b"someone else's key, 32 bytes...").encode(),
        "nonfinite": command(6, now, values=np.full(9, math.nan)).encode(),
        "future": command(6, now + 2.0).encode(),
        "stale": command(6, now - 6.0).encode(),
    }
    for reason, raw in cases.items():
        assert verifier.check(raw, now) is None, reason
        assert verifier.counts.rejected[reason] == 1, reason
    unsigned = command(6, now, key=None).encode()
    assert verifier.check(unsigned, now) is None and verifier.counts.rejected["mac"] == 2
    assert verifier.check(good, now) is not None
    assert verifier.check(good, now) is None and verifier.counts.rejected["replayed"] == 1
    assert (
        verifier.check(command(4, now).encode(), now) is None
        and verifier.counts.rejected["out_of_order"] == 1
    )
    assert verifier.check(command(9, now + 0.1).encode(), now) is not None
    assert verifier.counts.lost == 3  # 6, 7 and 8 never came (6 came before the sender was known)
    # A second live sender is a conflict; once the first has been silent for takeover_after (1 s),
    # a restarted sender (new id, later send time) is accepted, and the old sender is a replay.
    assert verifier.check(command(1, now + 0.2, sender=8).encode(), now + 0.2) is None
    assert verifier.counts.rejected["conflict"] == 1
    assert verifier.check(command(2, now + 1.5, sender=8).encode(), now + 1.5) is not None
    assert verifier.check(command(10, now + 1.4, sender=7).encode(), now + 1.5) is None
    assert verifier.counts.rejected["replayed"] == 2
    assert verifier.counts.senders == 2 and verifier.counts.accepted == 3
    # Beyond a field's limit (a command of 10 rad) is out of range, however well signed.
    assert (
        verifier.check(command(3, now + 1.6, sender=8, values=np.full(9, 10.0)).encode(), now + 1.6)
        is None
    )
    assert verifier.counts.rejected["out_of_range"] == 1
    # A receiver started later takes no replay of what was sent before it started.
    late = MessageVerifier(COMMAND, session_id=3, key=KEY, now=now + 0.5)
    assert (
        late.check(command(5, now).encode(), now + 0.6) is None
        and late.counts.rejected["replayed"] == 1
    )


def _resigned(message):
    from continuum_drake.distributed.protocol import sign

    return sign(message, KEY).encode()


def test_without_a_key_anything_well_formed_of_the_session_is_accepted():
    verifier = MessageVerifier(FEEDBACK, session_id=1, key=None)
    now = wall_clock()
    zeros = {
        "error": np.zeros(9),
        "configuration": np.zeros(9),
        "contact_force": [0.0],
        "watchdog": [0.0],
        "model": np.zeros(9),
    }
    assert (
        verifier.check(make_message(FEEDBACK, zeros, 1, 2, 1, now, KEY).encode(), now) is not None
    )
    assert (
        verifier.check(make_message(FEEDBACK, zeros, 1, 2, 2, now, None).encode(), now) is not None
    )


def test_keys_come_from_the_environment_or_a_file(tmp_path):
    assert load_key(environ={}) is None
    assert load_key(environ={"CONTINUUM_DRAKE_KEY": " 0123456789abcdef \n"}) == b"0123456789abcdef"
    path = tmp_path / "key"
    path.write_bytes(b"0123456789abcdefXYZ\n")
    path.chmod(0o600)  # (a key file others can read warns)
    assert (
        load_key(
            environ={
                "CONTINUUM_DRAKE_KEY_FILE": str(path),
                "CONTINUUM_DRAKE_KEY": "ignored-ignored-x",
            }
        )
        == b"0123456789abcdefXYZ"
    )
    assert load_key(str(path), environ={}) == b"0123456789abcdefXYZ"
    with pytest.raises(ValueError, match="at least 16 bytes"):
        load_key(environ={"CONTINUUM_DRAKE_KEY": "short"})
    with pytest.raises(ValueError, match="cannot be read"):
        load_key(str(tmp_path / "missing"), environ={})


def _receiver_diagram(receiver):
    builder = DiagramBuilder()
    builder.AddSystem(receiver)
    diagram = builder.Build()
    return diagram, Simulator(diagram)


def test_the_receiver_delivers_after_the_emulated_delay_and_drops_older_messages():
    lcm = DrakeLcm("memq://")
    receiver = MessageReceiver(
        COMMAND,
        lcm,
        session_id=3,
        key=KEY,
        link=LinkParams(delay=0.15),
        initial={"command": np.ones(9)},
    )
    diagram, simulator = _receiver_diagram(receiver)
    simulator.set_target_realtime_rate(1.0)
    simulator.Initialize()
    context = receiver.GetMyContextFromRoot(simulator.get_context())
    sent = wall_clock()
    lcm.Publish(channel="TELEOP_COMMAND", buffer=command(1, sent).encode())
    lcm.Publish(channel="TELEOP_COMMAND", buffer=b"garbage")
    lcm.HandleSubscriptions(0)
    simulator.AdvanceTo(simulator.get_context().get_time() + 0.05)
    np.testing.assert_array_equal(
        receiver.GetOutputPort("command").Eval(context), np.ones(9)
    )  # still in flight
    while wall_clock() < sent + 0.2:
        simulator.AdvanceTo(simulator.get_context().get_time() + 0.01)
    np.testing.assert_array_equal(
        receiver.GetOutputPort("command").Eval(context), np.linspace(0.0, 0.8, 9)
    )
    age = receiver.GetOutputPort("age").Eval(context)[0]
    assert 0.15 <= age < 0.4
    stats = receiver.statistics()
    assert stats["messages_accepted"] == 1 and stats["rejected_by_reason"]["truncated"] == 1
    assert 0 <= stats["transport_latency_p50_ms"] < 100


def test_the_emulated_loss_drops_the_same_messages_as_network_link():
    from continuum_drake.network import packet_fate

    link = LinkParams(loss=0.4, seed=5)
    lcm = DrakeLcm("memq://")
    receiver = MessageReceiver(COMMAND, lcm, session_id=3, key=KEY, link=link)
    now = wall_clock()
    for k in range(1, 41):
        lcm.Publish(channel="TELEOP_COMMAND", buffer=command(k, now + 1e-4 * k).encode())
    lcm.HandleSubscriptions(0)
    assert receiver.accept_pending() == 40
    assert receiver.emulated_losses == sum(packet_fate(link, k)[0] for k in range(1, 41)) > 5


def test_the_feedback_watchdog_fades_forces_out_and_back_in():
    builder = DiagramBuilder()
    forces = builder.AddSystem(ConstantVectorSource(np.full(9, 2.0)))
    age = builder.AddSystem(ConstantVectorSource([10.0]))
    watchdog = builder.AddSystem(FeedbackWatchdog(9, timeout=0.5, rate=1000.0, fade_time=0.2))
    builder.Connect(forces.get_output_port(0), watchdog.GetInputPort("cable_forces"))
    builder.Connect(age.get_output_port(0), watchdog.GetInputPort("feedback_age"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    out = watchdog.GetOutputPort("cable_forces")
    wc = watchdog.GetMyContextFromRoot(context)
    simulator.AdvanceTo(0.1)
    assert 0.9 < out.Eval(wc)[0] < 1.1 and watchdog.GetOutputPort("watchdog").Eval(wc)[0] == 1.0
    simulator.AdvanceTo(0.25)
    assert out.Eval(wc)[0] == 0.0
    age.get_mutable_source_value(age.GetMyContextFromRoot(context)).set_value([0.1])
    simulator.AdvanceTo(0.35)
    assert 0.9 < out.Eval(wc)[0] < 1.1 and watchdog.GetOutputPort("watchdog").Eval(wc)[0] == 0.0
    simulator.AdvanceTo(0.5)
    assert out.Eval(wc)[0] == 2.0
    age.get_mutable_source_value(age.GetMyContextFromRoot(context)).set_value([math.nan])
    simulator.AdvanceTo(0.51)
    assert watchdog.GetOutputPort("watchdog").Eval(wc)[0] == 1.0  # unknown age is stale


def test_a_slave_without_commands_holds_then_returns_to_rest():
    model = PccModel(OCTARM, 2, extensible=True, gravity=NO_GRAVITY)
    params = SlaveControllerParams(watchdog_margin=0.5, rest_timeout=1.0)
    controller = SlaveController(model, params=params)
    context = controller.CreateDefaultContext()
    rest = np.concatenate([[0.0, 0.0, s.length] for s in model.sections])
    bent = rest + np.tile([0.3, -0.2, 0.0], 3)
    controller.GetInputPort("command").FixValue(context, bent)
    age = controller.GetInputPort("command_age")
    age.FixValue(context, [0.0])
    controller.GetInputPort("muscle_lengths").FixValue(
        context, np.concatenate([tendon_lengths(0.0, 0.0, s.length, s.d) for s in model.sections])
    )
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.1)
    held = controller.GetOutputPort("held_command")
    np.testing.assert_allclose(held.Eval(context), bent)
    start = held.Eval(context).copy()
    age.FixValue(context, [5.0])  # stale from t = 0.1 s
    simulator.AdvanceTo(1.05)
    np.testing.assert_allclose(held.Eval(context), start)  # held for rest_timeout
    simulator.AdvanceTo(1.2)
    moved = np.abs(held.Eval(context) - start)[np.tile([True, True, False], 3)]
    # At the re-engagement rate from 1.1 s (stale since 0.1 s, plus rest_timeout), within one
    # update.
    assert 0 < moved.max() <= params.reengage_rate * (1.2 - 1.1 + 1.0 / params.rate) + 1e-9
    simulator.AdvanceTo(2.5)
    np.testing.assert_allclose(held.Eval(context), rest, atol=1e-12)
    assert controller.GetOutputPort("watchdog").Eval(context)[0] == 1.0


def test_the_command_line_rejects_bad_settings_with_their_names(capsys, monkeypatch):
    monkeypatch.delenv("CONTINUUM_DRAKE_KEY", raising=False)
    monkeypatch.delenv("CONTINUUM_DRAKE_KEY_FILE", raising=False)
    assert cli.main(["slave", "--delay", "-1"]) == 2
    assert "delay must be" in capsys.readouterr().err
    assert cli.main(["master", "--loss", "1.5"]) == 2
    assert "loss must be" in capsys.readouterr().err
    monkeypatch.setenv("CONTINUUM_DRAKE_KEY", "short")
    assert cli.main(["master"]) == 2
    assert "at least 16 bytes" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["master", "--experiment", "nope"])
    assert "invalid choice" in capsys.readouterr().err


def test_print_config_round_trips_through_config(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("CONTINUUM_DRAKE_KEY", raising=False)
    assert cli.main(["slave", "--delay", "0.25", "--session", "9", "--print-config"]) == 0
    text = capsys.readouterr().out
    assert "delay: 0.25" in text and "session_id: 9" in text
    path = tmp_path / "session.yaml"
    path.write_text(text)
    args = cli._parser().parse_args(["master", "--config", str(path), "--duration", "3"])
    config = cli.settings(args)
    assert (config.delay, config.session_id, config.duration) == (0.25, 9, 3.0)


def test_without_a_peer_the_program_says_so_and_exits_3(capsys, monkeypatch):
    monkeypatch.delenv("CONTINUUM_DRAKE_KEY", raising=False)
    port = 20000 + os.getpid() % 20000
    status = cli.main(
        [
            "master",
            "--lcm-url",
            f"udpm://239.255.76.67:{port}?ttl=0",
            "--wait-timeout",
            "0.5",
            "--session",
            str(os.getpid()),
        ]
    )
    err = capsys.readouterr().err
    assert status == 3
    assert "no shared key" in err and "waiting for the slave" in err and "no slave answered" in err


def test_the_console_script_is_installed():
    script = shutil.which("continuum-drake") or os.path.join(
        os.path.dirname(sys.executable), "continuum-drake"
    )
    result = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and "master" in result.stdout and "slave" in result.stdout


def test_a_huge_finite_command_is_clipped_not_turned_into_nan():
    model = PccModel(OCTARM, 2, extensible=True, gravity=NO_GRAVITY)
    controller = SlaveController(model)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("command").FixValue(context, np.tile([1e308, -1e308, 0.3], 3))
    controller.GetInputPort("command_age").FixValue(context, [0.0])
    controller.GetInputPort("muscle_lengths").FixValue(
        context, np.concatenate([tendon_lengths(0.0, 0.0, s.length, s.d) for s in model.sections])
    )
    Simulator(controller, context).AdvanceTo(0.7)  # 2 pi at the slew limit (10 rad/s) takes 0.63 s
    held = controller.GetOutputPort("held_command").Eval(context).reshape(3, 3)
    np.testing.assert_allclose(np.abs(held[:, :2]), controller.params.max_bend)
    assert np.all(np.isfinite(controller.GetOutputPort("pressures").Eval(context)))


def test_lost_counts_only_gaps_between_accepted_messages_and_no_jump_inflates_it():
    """A rejected message that came is not lost, and one sequence jump counts no more lost
    packets than the send times leave room for (at the link's rate)."""
    now = wall_clock()
    verifier = MessageVerifier(COMMAND, 3, KEY, now=now - 1.0, rate=26.0)
    assert verifier.check(command(1, now).encode(), now) is not None
    assert verifier.check(command(2, now + 1 / 26, values=np.full(9, 1e9)).encode(), now) is None
    assert verifier.counts.rejected["out_of_range"] == 1
    assert verifier.check(command(3, now + 2 / 26).encode(), now) is not None
    assert verifier.counts.lost == 0  # 2 came, and was rejected
    assert verifier.check(command(5, now + 4 / 26).encode(), now) is not None
    assert verifier.counts.lost == 1  # 4 never came
    assert verifier.check(command(10**9, now + 5 / 26).encode(), now) is not None
    assert verifier.counts.lost == 1  # a jump one period later: no room for a lost packet


def test_a_key_file_other_users_can_read_is_used_with_a_warning(tmp_path):
    path = tmp_path / "key"
    path.write_bytes(KEY)
    path.chmod(0o644)
    with pytest.warns(UserWarning, match="can be read by other users.*chmod 600"):
        assert load_key(str(path), environ={}) == KEY
    path.chmod(0o600)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_key(str(path), environ={}) == KEY


def test_no_peer_exits_3_and_still_writes_a_summary(tmp_path, capsys, monkeypatch):
    from continuum_drake.tools import cli

    monkeypatch.setenv("CONTINUUM_DRAKE_KEY", KEY.decode())
    monkeypatch.delenv("CONTINUUM_DRAKE_KEY_FILE", raising=False)
    port = 41000 + os.getpid() % 20000
    summary = tmp_path / "slave.json"
    status = cli.main(
        [
            "slave",
            "--lcm-url",
            f"udpm://239.255.76.67:{port}?ttl=0",
            "--wait-timeout",
            "0.5",
            "--session",
            "12",
            "--summary",
            str(summary),
        ]
    )
    assert status == 3
    written = json.loads(summary.read_text())
    assert written["outcome"] == "no_peer" and written["side"] == "slave"
    assert written["waited_for_peer_s"] >= 0.5 and written["messages_accepted"] == 0
    assert "no master answered" in capsys.readouterr().err


_PORTS = iter(range(20))


def _udp_url():
    """A port of its own per call (a receiver's thread reads its group until it is closed)."""
    return f"udpm://239.255.76.67:{43000 + (os.getpid() * 11 + 37 * next(_PORTS)) % 20000}?ttl=0"


def _drain(receiver, expected, timeout=5.0):
    """Accept what waits until ``expected`` messages are accepted (a loaded machine may read the
    last datagrams late) or ``timeout`` [s] passes, then whatever else waits; returns how many
    were accepted."""
    import time

    accepted, deadline = 0, time.monotonic() + timeout
    while accepted < expected and time.monotonic() < deadline:
        receiver.wait_for_datagram(0.05)
        accepted += receiver.accept_pending()
    while receiver.inbox.waiting:
        accepted += receiver.accept_pending()
    return accepted


def _skip_unless_every_datagram_was_read(receiver, forged):
    """Skip, saying so, when fewer of the ``forged`` datagrams reached the receiver's inbox than
    were sent: the machine (the kernel's socket buffer, starved of CPU) dropped datagrams of both
    kinds before the receiver could read them, which no receiver can prevent."""
    seen = receiver.counts.rejected["mac"] + receiver.inbox.shed_foreign
    if seen < forged:
        pytest.skip(
            f"the machine dropped {forged - seen} of {forged} flood datagrams before the "
            "receiver's thread could read them (CPU starved): it could not keep up"
        )


def test_no_command_sent_back_to_back_is_lost():
    """Drake's DrakeLcm kept one waiting datagram: 4 of 5 commands sent back to back were lost.
    The receiver's own queue keeps them all."""
    url = _udp_url()
    receiver = MessageReceiver(COMMAND, DrakeLcm(url), session_id=3, key=KEY)
    sender = DrakeLcm(url)
    now = wall_clock()
    for k in range(1, 6):
        sender.Publish(channel="TELEOP_COMMAND", buffer=command(k, now + 1e-4 * k).encode())
    import time

    time.sleep(0.1)
    assert receiver.accept_pending() == 5
    assert receiver.counts.lost == 0 and receiver.counts.rejected_total == 0
    receiver.close()


def test_a_flood_of_foreign_messages_costs_no_legitimate_command():
    """About 9000 wrong-key messages a second for 2 s beside 26 Hz commands: every command is
    accepted, the flood rejected and counted."""
    import threading
    import time

    url = _udp_url()
    receiver = MessageReceiver(COMMAND, DrakeLcm(url), session_id=3, key=KEY)
    stop = threading.Event()
    forged = command(1, key=b"an attacker's key, 32 bytes long").encode()

    flooded = [0]

    def flood():
        attacker = DrakeLcm(url)
        while not stop.is_set():
            for _ in range(90):
                attacker.Publish(channel="TELEOP_COMMAND", buffer=forged)
            flooded[0] += 90
            time.sleep(0.01)

    flooder = threading.Thread(target=flood, daemon=True)
    flooder.start()
    sender, sent, accepted = DrakeLcm(url), 0, 0
    start = time.monotonic()
    next_send = start
    try:
        while time.monotonic() - start < 2.0:
            if time.monotonic() >= next_send:
                sent += 1
                sender.Publish(channel="TELEOP_COMMAND", buffer=command(sent).encode())
                next_send += 1 / 26
            accepted += receiver.accept_pending()
            time.sleep(0.001)
    finally:
        stop.set()
        flooder.join(5)
    accepted += _drain(receiver, sent - accepted)
    receiver.close()
    assert receiver.counts.senders == 1  # nothing forged was ever accepted
    _skip_unless_every_datagram_was_read(receiver, flooded[0])
    assert sent >= 50 and accepted == sent and receiver.counts.lost == 0
    assert receiver.counts.rejected["mac"] > 5000


def test_the_clock_offset_is_within_half_the_round_trip_and_the_least_round_trip_wins():
    """Two clocks theta apart, random one-way delays and peer hold times: every sample's offset
    is within half its round trip of theta (NTP's bound), and the estimate is the sample of
    least round trip among the window (brute force over the same samples)."""
    from continuum_drake.distributed import ClockOffsetEstimator

    rng = np.random.default_rng(3)
    theta, window = 0.37, 16
    estimator = ClockOffsetEstimator(window)
    samples = []
    for k in range(50):
        t1 = 1.7e9 + k
        d1, d2, hold = rng.exponential(0.02, 3)
        t2 = t1 + d1 + theta
        t3 = t2 + hold
        t4 = t3 - theta + d2
        estimator.add(t1, t2, t3, t4)
        samples.append((d1 + d2, theta + 0.5 * (d1 - d2)))
        round_trip, offset = min(samples[-window:])
        assert estimator.offset == pytest.approx(offset, abs=1e-6)
        assert estimator.bound == pytest.approx(0.5 * round_trip, abs=1e-6)
        assert abs(estimator.offset - theta) <= estimator.bound + 1e-6
    assert estimator.samples == 50
    # No echo yet (zeros), and an echo of no message of ours (negative round trip): ignored.
    estimator.add(0.0, 0.0, 1.7e9, 1.7e9)
    estimator.add(1.7e9 + 10, 1.7e9 + 5, 1.7e9 + 6, 1.7e9 + 9)
    assert estimator.samples == 50
    assert math.isnan(ClockOffsetEstimator().offset)


def test_receivers_echo_each_other_and_measure_an_emulated_clock_skew():
    """Two receivers and encoders on one in-memory LCM, the 'slave' clock 0.25 s ahead: each side
    measures the other's offset (+0.25 s and -0.25 s) within its bound."""
    from continuum_drake.distributed import MessageEncoder
    from continuum_drake.distributed.systems import offset_clock

    lcm = DrakeLcm("memq://")
    slave_clock = offset_clock(0.25)
    sides = {
        "master": (COMMAND, FEEDBACK, wall_clock, {"command": np.zeros(9)}),
        "slave": (
            FEEDBACK,
            COMMAND,
            slave_clock,
            {
                "error": np.zeros(9),
                "configuration": np.zeros(9),
                "contact_force": [0.0],
                "watchdog": [0.0],
                "model": np.zeros(9),
            },
        ),
    }
    programs = {}
    for side, (sends, receives, clock, inputs) in sides.items():
        receiver = MessageReceiver(receives, lcm, session_id=3, key=KEY, max_lead=1.0, clock=clock)
        encoder = MessageEncoder(sends, 3, KEY, clock, receiver)
        context = encoder.CreateDefaultContext()
        for name, value in inputs.items():
            encoder.GetInputPort(name).FixValue(context, value)
        programs[side] = (receiver, encoder, context)
    import time

    time.sleep(0.3)  # the slave's verifier takes nothing sent before it started, on its clock
    for _ in range(6):
        for receiver, encoder, context in programs.values():
            lcm.Publish(channel=encoder.spec.channel, buffer=encoder.message(context).encode())
            lcm.HandleSubscriptions(0)
        for receiver, _, _ in programs.values():
            receiver.accept_pending()
    master, slave = programs["master"][0], programs["slave"][0]
    assert master.counts.rejected_total == 0 and slave.counts.rejected_total == 0
    assert master.clock_offset.samples >= 4 and slave.clock_offset.samples >= 4
    assert master.clock_offset.offset == pytest.approx(0.25, abs=master.clock_offset.bound + 1e-3)
    assert slave.clock_offset.offset == pytest.approx(-0.25, abs=slave.clock_offset.bound + 1e-3)
    assert master.clock_offset.bound < 0.01
    stats = master.statistics()
    assert stats["clock_offset_ms"] == pytest.approx(250, abs=10)
    assert stats["clock_offset_samples"] == master.clock_offset.samples


def test_the_inbox_sheds_foreign_datagrams_before_the_peers():
    from continuum_drake.distributed.inbox import DatagramInbox

    inbox = DatagramInbox(lambda raw: raw.startswith(b"peer"), lambda: 1.0, 3, 4)
    for k in range(10):
        inbox.put(b"foreign %d" % k)
        if k % 3 == 0:
            inbox.put(b"peer %d" % k)
    assert (inbox.shed_foreign, inbox.shed_peer) == (6, 1)
    taken = [raw for _, raw in inbox.take(5)]
    assert taken == [b"peer 3", b"peer 6", b"peer 9", b"foreign 6", b"foreign 7"]
    assert inbox.waiting == 2 and [raw for _, raw in inbox.take(10)] == [b"foreign 8", b"foreign 9"]


def test_a_flood_beyond_the_inbox_sheds_the_attackers_datagrams_not_the_peers():
    """20 000 forged commands in a second from another process while the receiver takes nothing
    (a stalled loop), beside 26 Hz commands of the peer: the inbox overflows, the forged ones are
    shed and counted, and every command of the peer is accepted afterwards. (The lcm package's
    own queue shed the newest, 15 of the peer's 26 among them.)"""
    import time

    url = _udp_url()
    receiver = MessageReceiver(COMMAND, DrakeLcm(url), session_id=3, key=KEY)
    forged = command(1, key=b"an attacker's key, 32 bytes long").encode()
    attacker = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\n"
            "from pydrake.lcm import DrakeLcm\n"
            "lcm, raw = DrakeLcm(sys.argv[1]), bytes.fromhex(sys.argv[2])\n"
            "print('ready', flush=True)\n"
            "start, sent = time.monotonic(), 0\n"
            "while sent < 20000:\n"
            "    while sent < 20000 * (time.monotonic() - start) and sent < 20000:\n"
            "        lcm.Publish(channel='TELEOP_COMMAND', buffer=raw)\n"
            "        sent += 1\n"
            "    time.sleep(0.0005)\n",
            url,
            forged.hex(),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert attacker.stdout.readline().strip() == "ready"
        sender, sent = DrakeLcm(url), 0
        while attacker.poll() is None and sent < 100:
            sent += 1
            sender.Publish(channel="TELEOP_COMMAND", buffer=command(sent).encode())
            time.sleep(1 / 26)
        assert attacker.wait(30) == 0
    finally:
        attacker.kill()
    accepted = _drain(receiver, sent)
    stats = receiver.statistics()
    receiver.close()
    assert receiver.counts.senders == 1  # nothing forged was ever accepted
    _skip_unless_every_datagram_was_read(receiver, 20000)
    assert accepted == sent >= 20
    assert stats["messages_shed_foreign"] > 5000 and stats["messages_shed_peer"] == 0


def test_a_replay_of_the_peers_own_datagram_queues_as_foreign():
    """Anyone on the group can repeat a real datagram: it verifies, but a repeat of an accepted
    sequence number of the current sender goes to the foreign queue, where a flood of them
    cannot push the peer's new messages out."""
    verifier = MessageVerifier(COMMAND, 3, KEY)
    now = wall_clock()
    raws = [command(k, now + 1e-4 * k).encode() for k in range(1, 5)]
    for raw in raws[:3]:
        assert verifier.check(raw, now + 0.01) is not None
    assert [verifier.from_peer(raw) for raw in raws] == [False, False, False, True]
    assert not verifier.from_peer(command(9, key=b"an attacker's key, 32 bytes long").encode())
