"""``RosRecorder``'s writers: the forked writer process writes the same bag as the inline one,
raises its errors in the loop's process, and finishes the bag when the recording process is
killed."""

import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml
from bag_readers import read_with_mcap, read_with_rosbags
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Sine

from continuum_drake.data.recorder import RecordingConfig, RosRecorder, named_signal
from continuum_drake.data.writer import writer_process_possible
from continuum_drake.simulation import run_diagram


def _recorded_run(directory, writer):
    builder = DiagramBuilder()
    sine = builder.AddSystem(Sine([1.0, 2.0], [3.0, 5.0], [0.0, 0.5]))
    config = RecordingConfig(directory, rate=50.0, stamp_origin="zero", writer=writer)
    signal = named_signal("/signals/sine", "sine", ["a", "b"], ["m", "rad"])
    recorder = builder.AddSystem(RosRecorder(config, [signal], "<robot name='r'/>"))
    builder.Connect(sine.get_output_port(0), recorder.GetInputPort("sine"))
    run_diagram(builder.Build(), 2.5)
    assert recorder.writer == writer
    return recorder


def test_the_writer_process_writes_what_the_inline_writer_writes(tmp_path):
    if not writer_process_possible():  # another test's thread still runs: forking would be unsafe
        pytest.skip("other Python threads run in this process; the recorder would write inline")
    _recorded_run(str(tmp_path / "process"), "process")
    _recorded_run(str(tmp_path / "inline"), "inline")
    for read in (read_with_rosbags, read_with_mcap):
        process, types = read(str(tmp_path / "process"))
        inline, _ = read(str(tmp_path / "inline"))
        assert types["/signals/sine"] == "continuum_drake_msgs/msg/NamedVector"
        assert len(process["/signals/sine"]) == 126  # 50 Hz from t = 0 to 2.5 s
        assert [t for t, _ in process["/signals/sine"]] == [t for t, _ in inline["/signals/sine"]]
        np.testing.assert_array_equal(
            [m.values for _, m in process["/signals/sine"]],
            [m.values for _, m in inline["/signals/sine"]],
        )
    files = sorted(f for f in os.listdir(tmp_path / "process") if f.endswith(".mcap"))
    assert len(files) == 3  # split every 1 s of simulated time


def test_the_writer_processes_errors_are_raised_in_the_loop(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    signal = named_signal("/v", "v", ["a"], [""])
    with pytest.raises(ValueError, match="exists and is not empty"):
        RosRecorder(RecordingConfig(str(tmp_path / "full")), [signal])
    recorder = RosRecorder(RecordingConfig(str(tmp_path / "bag")), [signal])
    recorder.write_sample(1.0, {"v": np.array([1.0])})
    recorder.write_sample(0.5, {"v": np.array([2.0])})  # goes back in time: refused there
    with pytest.raises(ValueError, match="must not decrease"):
        for _ in range(100):  # raised at a later sample, or at the latest by close
            recorder.write_sample(2.0, {"v": np.array([3.0])})
            time.sleep(0.01)
        recorder.close()
    recorder.close()  # idempotent
    assert len(read_with_rosbags(str(tmp_path / "bag"))[0]["/v"]) == 1


def test_a_killed_recording_process_leaves_a_finished_bag(tmp_path):
    """A process that records 2.5 s of samples and is then killed (SIGKILL: no finally, no
    atexit): its writer process still writes every sample sent and finishes the bag."""
    bag = tmp_path / "bag"
    script = textwrap.dedent(
        f"""
        import os, signal
        import numpy as np
        from continuum_drake.data.recorder import RecordingConfig, RosRecorder, named_signal
        config = RecordingConfig({str(bag)!r}, stamp_origin="zero", writer="process")
        recorder = RosRecorder(config, [named_signal("/v", "v", ["a"], [""])])
        for k in range(251):
            recorder.write_sample(k * 0.01, {{"v": np.array([float(k)])}})
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    process = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert process.returncode == -9, process.stderr
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        metadata = bag / "metadata.yaml"
        if metadata.exists():
            info = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
            if info["message_count"] == 251:
                break
        time.sleep(0.2)
    messages, _ = read_with_rosbags(str(bag))
    assert [m.values[0] for _, m in messages["/v"]] == [float(k) for k in range(251)]
