"""The live view (``FoxgloveLive``, ``--foxglove``): a WebSocket client of Foxglove's protocol
subscribes to the server and decodes messages on every advertised topic."""

import threading
import time

import pytest
from scripts import start_teleoperation

from continuum_drake.data import Topic
from continuum_drake.data import ros_types as rt
from continuum_drake.data.foxglove_live import FoxgloveLive
from continuum_drake.tools.foxglove_probe import free_port, receive, receive_when_up


def test_a_client_decodes_every_topic_and_gets_the_latched_description():
    topics = [
        Topic("/joint_states", rt.JOINT_STATE),
        Topic("/robot_description", rt.STRING, latched=True),
        Topic("/signals/watchdog", rt.NAMED_VECTOR),
    ]
    live = FoxgloveLive(topics, port=0)
    try:
        live.write("/robot_description", rt.string_message("<robot name='r'/>"), 0)
        stop = threading.Event()

        def publish():  # messages keep coming while the client connects
            k = 0
            while not stop.is_set():
                t = k * 10_000_000
                live.write("/joint_states", rt.joint_state(t, ["a"], [k]), t)
                live.write("/signals/watchdog", rt.named_vector(t, ["tripped"], [""], [0]), t)
                k += 1
                time.sleep(0.01)

        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        channels, received = receive(f"ws://127.0.0.1:{live.port}", seconds=20, wanted=3)
        stop.set()
        thread.join()
    finally:
        live.close()
    assert set(channels) == {t.name for t in topics}
    assert {t: c["schemaName"] for t, c in channels.items()} == {t.name: t.typename for t in topics}
    assert all(len(received[t.name]) >= 1 for t in topics), {k: len(v) for k, v in received.items()}
    assert received["/robot_description"][0][2].data == "<robot name='r'/>"  # latched: resent
    positions = [m.position[0] for _, _, m in received["/joint_states"]]
    assert positions == sorted(positions)
    with pytest.raises(ValueError, match="closed"):
        live.write("/joint_states", rt.joint_state(0, ["a"], [0]), 0)


@pytest.mark.slow
def test_a_running_teleoperation_is_served_live(tmp_path):
    """diagrams/teleoperation.py --foxglove PORT in its own process: the client receives the
    robot's description, joint states and TF, and every other advertised topic."""
    port = free_port()
    process = start_teleoperation(tmp_path, "--foxglove", str(port))
    try:
        channels, received = receive_when_up(f"ws://127.0.0.1:{port}", 120, 2, process)
        assert process.poll() is None, (tmp_path / "stderr.txt").read_text()[-2000:]
    finally:
        process.kill()
        process.wait(timeout=30)
    assert channels, "no advertisement"
    assert {"/joint_states", "/tf", "/robot_description", "/master/cables"} <= set(channels)
    missing = [t for t in channels if not received.get(t)]
    assert not missing, missing
    assert "<robot" in received["/robot_description"][0][2].data
    assert len(received["/tf"][-1][2].transforms) > 10
