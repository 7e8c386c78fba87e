"""RosbagWriter's folders read back by two independent readers: rosbags (its rosbag2 reader and
type system) and mcap with mcap-ros2-support; a writer killed mid-run leaves a bag that reads."""

import glob
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from bag_readers import read_with_mcap, read_with_rosbags

from continuum_drake.data import RosbagWriter, Topic
from continuum_drake.data import ros_types as rt

T0 = 1_700_000_000_000_000_000


def write_sample(directory, steps=120, split=0.5):
    topics = [
        Topic("/joint_states", rt.JOINT_STATE),
        Topic("/robot_description", rt.STRING, latched=True),
        Topic("/signals/watchdog", rt.NAMED_VECTOR),
        Topic("/contact", rt.WRENCH_STAMPED),
    ]
    with RosbagWriter(str(directory), topics, split_duration=split) as writer:
        writer.write("/robot_description", rt.string_message("<robot name='r'/>"), T0)
        for k in range(steps):
            t = T0 + k * 10_000_000
            writer.write("/joint_states", rt.joint_state(t, ["a", "b"], [k, -k], [1, 2]), t)
            writer.write("/signals/watchdog", rt.named_vector(t, ["tripped"], [""], [k % 2]), t)
            writer.write("/contact", rt.wrench_stamped(t, "surface", [0, 0, k], [0, 0, 0]), t)


def test_both_readers_see_every_message_with_its_type_and_stamp(tmp_path):
    bag = tmp_path / "bag"
    write_sample(bag)
    for read in (read_with_rosbags, read_with_mcap):
        messages, types = read(str(bag))
        assert types == {
            "/joint_states": rt.JOINT_STATE,
            "/robot_description": rt.STRING,
            "/signals/watchdog": rt.NAMED_VECTOR,
            "/contact": rt.WRENCH_STAMPED,
        }, read.__name__
        assert {k: len(v) for k, v in messages.items()} == {
            "/joint_states": 120,
            "/robot_description": 1,
            "/signals/watchdog": 120,
            "/contact": 120,
        }
        times = [t for t, _ in messages["/joint_states"]]
        assert times == [T0 + k * 10_000_000 for k in range(120)]
        for t, message in messages["/joint_states"]:
            stamp = message.header.stamp
            assert stamp.sec * 1_000_000_000 + stamp.nanosec == t
        last = messages["/joint_states"][-1][1]
        assert list(last.name) == ["a", "b"] and list(last.position) == [119.0, -119.0]
        assert messages["/contact"][-1][1].wrench.force.z == 119.0
        assert list(messages["/signals/watchdog"][1][1].values) == [1.0]
    # Split by recorded time: 1.2 s in files of 0.5 s.
    assert len(glob.glob(str(bag / "*.mcap"))) == 3


def test_a_writer_killed_mid_run_leaves_the_finished_files_readable(tmp_path):
    bag = tmp_path / "killed"
    program = textwrap.dedent(
        f"""
        import os, signal
        from continuum_drake.data import RosbagWriter, Topic
        from continuum_drake.data import ros_types as rt
        writer = RosbagWriter({str(bag)!r}, [Topic("/joint_states", rt.JOINT_STATE)], 0.5)
        for k in range(130):
            t = {T0} + k * 10_000_000
            writer.write("/joint_states", rt.joint_state(t, ["a"], [k]), t)
        os.kill(os.getpid(), signal.SIGKILL)  # no close: the last file has no footer
        """
    )
    process = subprocess.run([sys.executable, "-c", program], timeout=120)
    assert process.returncode == -signal.SIGKILL
    assert len(glob.glob(str(bag / "*.mcap"))) == 3  # two finished, one cut short
    messages, _ = read_with_rosbags(str(bag))
    assert len(messages["/joint_states"]) == 100  # the two finished files, 0.5 s each
    stamps = np.array([t for t, _ in messages["/joint_states"]])
    assert np.all(np.diff(stamps) == 10_000_000)


def test_bad_topics_and_folders_are_named(tmp_path):
    with pytest.raises(ValueError, match="topic name"):
        Topic("joint_states", rt.JOINT_STATE)
    with pytest.raises(ValueError, match="typename"):
        Topic("/x", "std_msgs/msg/Float64")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "file").write_text("x")
    with pytest.raises(ValueError, match="is not empty"):
        RosbagWriter(str(tmp_path / "full"), [Topic("/x", rt.STRING)])
    with RosbagWriter(str(tmp_path / "ok"), [Topic("/x", rt.STRING)]) as writer:
        with pytest.raises(ValueError, match="topic must be one of"):
            writer.write("/y", rt.string_message("z"), T0)
    with pytest.raises(ValueError, match="is closed"):
        writer.write("/x", rt.string_message("z"), T0)
    with pytest.raises(ValueError, match="names, units and values"):
        rt.named_vector(T0, ["a"], [], [1.0])
