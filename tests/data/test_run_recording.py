"""``--bag DIR`` on the diagrams/ scripts (``data.run_recording``): each run built inside
``recording_runs`` records its own bag, closed when the run ends, read back by rosbags and mcap;
worker processes record too; outside it nothing is recorded."""

import multiprocessing
import os

import numpy as np
import pytest
from bag_readers import read_with_mcap, read_with_rosbags
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from continuum_drake.data.recorder import urdf_joint_names
from continuum_drake.data.run_recording import (
    BAG_ROOT_VARIABLE,
    AddRunRecorder,
    record_trajectory,
    recording_runs,
    run_recording,
)
from continuum_drake.experiments.pcc_steps import experiment_model
from continuum_drake.experiments.scripting import records_runs
from continuum_drake.pcc import PccPlant
from continuum_drake.simulation import run_diagram


def _diagram(model, recorded=True):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", PccPlant(model))
    tau = builder.AddSystem(ConstantVectorSource(np.full(model.nq, 0.2)))
    builder.Connect(tau.get_output_port(0), plant.GetInputPort("tau"))
    recorder = AddRunRecorder(
        builder,
        "step run",
        model,
        plant.GetOutputPort("state"),
        {"tip_position": plant.GetOutputPort("tip_position")},
        {"tip_position": ["m"] * 3},
    )
    return builder.Build(), recorder


def test_a_run_inside_recording_runs_records_its_bag_and_run_diagram_closes_it(tmp_path):
    model = experiment_model()
    with recording_runs(str(tmp_path / "bags")) as root:
        assert os.environ[BAG_ROOT_VARIABLE] == root
        diagram, recorder = _diagram(model)
        run_diagram(diagram, 0.5)
        second, second_recorder = _diagram(model)  # the same label: a folder of its own
        second_recorder.close()
    assert BAG_ROOT_VARIABLE not in os.environ
    assert recorder is not None and sorted(os.listdir(root)) == ["step_run", "step_run-2"]
    for read in (read_with_rosbags, read_with_mcap):  # complete: metadata and files finished
        messages, types = read(os.path.join(root, "step_run"))
        assert types["/joint_states"] == "sensor_msgs/msg/JointState"
        assert types["/tf"] == "tf2_msgs/msg/TFMessage"
        assert types["/signals/tip_position"] == "continuum_drake_msgs/msg/NamedVector"
        assert len(messages["/joint_states"]) == 51  # 100 Hz from t = 0 to 0.5 s
        assert len(messages["/robot_description"]) == 1
        stamps = [t for t, _ in messages["/signals/tip_position"]]
        assert np.allclose(np.diff(stamps), 1e7) and stamps[0] == 0  # stamp_origin "zero"
    messages, _ = read_with_rosbags(os.path.join(root, "step_run"))
    last = messages["/joint_states"][-1][1]
    assert list(last.name) == urdf_joint_names(model)
    tip = messages["/signals/tip_position"][-1][1]
    assert list(tip.units) == ["m"] * 3 and np.linalg.norm(tip.values) > 0.3


def test_outside_recording_runs_nothing_is_recorded(tmp_path):
    assert run_recording("anything") is None
    diagram, recorder = _diagram(experiment_model())
    assert recorder is None and not diagram.HasSubsystemNamed("bag_recorder")


def test_worker_processes_record_into_folders_of_their_own(tmp_path):
    with recording_runs(str(tmp_path)):
        with multiprocessing.get_context("spawn").Pool(2) as pool:
            configs = pool.map(run_recording, ["worker"] * 4)
    folders = sorted(os.path.basename(c.directory) for c in configs)
    assert folders == ["worker", "worker-2", "worker-3", "worker-4"]


def test_a_computed_trajectory_is_written_at_the_recording_rate(tmp_path):
    model = experiment_model()
    times = np.arange(0, 1.0001, 0.001)
    states = np.zeros((len(times), 2 * model.nq))
    states[:, 0] = times
    with recording_runs(str(tmp_path)):
        folder = record_trajectory("steps", model, times, states, {"load": times})
        with pytest.raises(ValueError, match=r"states must have shape \(T, 16\)"):
            record_trajectory("bad", model, times, states[:, :3])
        with pytest.raises(ValueError, match="times must be"):
            record_trajectory("bad", model, times[::-1], states)
    assert sorted(os.listdir(tmp_path)) == ["steps"]  # refused runs reserve no folder
    messages, _ = read_with_mcap(folder)
    assert len(messages["/joint_states"]) == 101 and len(messages["/signals/load"]) == 101
    assert abs(messages["/signals/load"][-1][1].values[0] - 1.0) < 1e-12


def test_bad_folders_and_units_are_named(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="directory .* is a file"):
        with recording_runs(str(tmp_path / "file")):
            pass
    with recording_runs(str(tmp_path / "bags")):
        builder = DiagramBuilder()
        model = experiment_model()
        plant = builder.AddSystem(PccPlant(model))
        with pytest.raises(ValueError, match=r"units\['tip_position'\] has 2 entries"):
            AddRunRecorder(
                builder,
                "x",
                model,
                plant.GetOutputPort("state"),
                {"tip_position": plant.GetOutputPort("tip_position")},
                {"tip_position": ["m", "m"]},
            )


def test_records_runs_reads_bag_from_the_arguments(tmp_path):
    seen = []

    @records_runs
    def main(argv=None):
        seen.append(os.environ.get(BAG_ROOT_VARIABLE))

    main(["--quick", "--bag", str(tmp_path / "b")])
    main(["--quick"])
    assert seen == [str(tmp_path / "b"), None]
    assert not (tmp_path / "b").exists()  # made by the first run that records, not before
    (tmp_path / "file").write_text("x")
    with pytest.raises(SystemExit) as exit_info:  # a usage error, not a traceback
        main(["--bag", str(tmp_path / "file")])
    assert exit_info.value.code == 2 and len(seen) == 2
