"""A recorded teleoperation run (``TeleopConfig.recording``, ``--bag``): its rosbag2 folder holds
the slave's joints, TF and URDF, the master's cables, the contact wrench and the project's
signals, with correct stamps; the TF chain reproduces the model's tip; Ctrl-C leaves a finished
bag."""

import os
import signal
import time
from dataclasses import replace

import numpy as np
import pytest
import yaml
from bag_readers import read_with_mcap, read_with_rosbags
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform
from scripts import start_teleoperation

from continuum_drake.data import ros_types as rt
from continuum_drake.data.recorder import MASTER_BASE_OFFSET, RecordingConfig, urdf_joint_names
from continuum_drake.experiments.teleoperation import experiment_config
from continuum_drake.kinematics import section_transforms
from continuum_drake.teleop.simulate import simulate_teleoperation


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    bag = str(tmp_path_factory.mktemp("recorded") / "bag")
    config = experiment_config("unknown_obstacle", 0.1, duration=1.0)
    config = replace(config, recording=RecordingConfig(bag, rate=50.0, stamp_origin="zero"))
    run = simulate_teleoperation(config)
    return bag, run


def test_the_bag_holds_the_loops_topics_with_their_types_and_stamps(recorded):
    bag, run = recorded
    for read in (read_with_rosbags, read_with_mcap):
        messages, types = read(bag)
        for topic, typename in {
            "/joint_states": rt.JOINT_STATE,
            "/tf": rt.TF_MESSAGE,
            "/robot_description": rt.STRING,
            "/master/cables": rt.JOINT_STATE,
            "/slave/contact_wrench": rt.WRENCH_STAMPED,
            "/master/hand_wrench/section0": rt.WRENCH_STAMPED,
            "/signals/pressures": rt.NAMED_VECTOR,
            "/signals/watchdog": rt.NAMED_VECTOR,
            "/signals/master_configuration": rt.NAMED_VECTOR,
        }.items():
            assert types[topic] == typename, (read.__name__, topic)
        stamps = [t for t, _ in messages["/joint_states"]]
        assert stamps == [k * 20_000_000 for k in range(51)]  # 50 Hz from t = 0 to 1 s
        assert len(messages["/robot_description"]) == 1
        cables = messages["/master/cables"][-1][1]
        assert len(cables.name) == 9 and len(cables.effort) == 9
    messages, _ = read_with_rosbags(bag)
    model = run.model
    names = urdf_joint_names(model)
    state = messages["/joint_states"][-1][1]
    assert list(state.name) == names
    # The recorded joints are the logged slave state at the same time, in URDF coordinates.
    from continuum_drake.pcc.multibody_chain import multibody_projection

    P, p0 = multibody_projection(model)
    k = int(np.argmin(np.abs(run.times - 1.0)))
    q = run.signals["slave_state"][k, : model.nq]
    np.testing.assert_allclose(state.position, P @ q + p0, atol=1e-9)


def test_the_tf_chain_reproduces_the_models_tip(recorded):
    """Compose the recorded transforms from world to tip (the URDF's joints) and compare with
    ``PccModel.tip_position`` of the recorded state: URDF kinematics against the model's."""
    bag, run = recorded
    messages, _ = read_with_rosbags(bag)
    model = run.model
    nq = model.nq
    t, tf = messages["/tf"][-1]
    parent_of = {}
    for transform in tf.transforms:
        p, r = transform.transform.translation, transform.transform.rotation
        X = RigidTransform(Quaternion(w=r.w, x=r.x, y=r.y, z=r.z), [p.x, p.y, p.z])
        parent_of[transform.child_frame_id] = (transform.header.frame_id, X)
    frame, X_world_tip = "tip", RigidTransform()
    while frame != "world":
        parent, X = parent_of[frame]
        X_world_tip = X @ X_world_tip
        frame = parent
    k = int(np.argmin(np.abs(run.times - t * 1e-9)))
    q = run.signals["slave_state"][k, :nq]
    np.testing.assert_allclose(X_world_tip.translation(), model.tip_position(q), atol=1e-9)
    assert {f"section{i}" for i in range(model.num_sections)} <= set(parent_of)
    # The master is the second robot on /tf: its last section's tip, composed back to world,
    # is the HaptOct's kinematics of the logged configuration beside the slave.
    frame, X_world_master = "master_section2", RigidTransform()
    while frame != "world":
        parent, X = parent_of[frame]
        X_world_master = X @ X_world_master
        frame = parent
    q_master = run.signals["master_configuration"][k].reshape(3, 3)
    X_expected = section_transforms(q_master)[-1]
    np.testing.assert_allclose(
        X_world_master.translation(), X_expected[:3, 3] + MASTER_BASE_OFFSET, atol=1e-9
    )
    # /robot_description is a URDF Drake parses, with the recorded joints.
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(messages["/robot_description"][0][1].data, "urdf")
    plant.Finalize()
    assert plant.num_positions() == len(urdf_joint_names(model))


def test_bag_settings_are_checked_by_name(tmp_path):
    with pytest.raises(ValueError, match="directory"):
        RecordingConfig("")
    with pytest.raises(ValueError, match="rate"):
        RecordingConfig(str(tmp_path / "b"), rate=0.0)
    with pytest.raises(ValueError, match="stamp_origin"):
        RecordingConfig(str(tmp_path / "b"), stamp_origin="gps")


@pytest.mark.slow
def test_ctrl_c_leaves_a_finished_bag(tmp_path):
    """diagrams/teleoperation.py --bag, interrupted by SIGINT after its first finished file:
    the metadata lists every MCAP file in the folder, and the bag reads."""
    bag = tmp_path / "bag"
    # 600 s simulated (the later --duration wins), so the run is still going when the first
    # file is finished, however fast the machine and however far the writer lags.
    process = start_teleoperation(tmp_path, "--bag", str(bag), "--duration", "600")
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and process.poll() is None:
            metadata = bag / "metadata.yaml"
            if metadata.exists():
                info = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
                if info["relative_file_paths"]:
                    break
            time.sleep(0.2)
        assert process.poll() is None, (tmp_path / "stderr.txt").read_text()[-2000:]
        process.send_signal(signal.SIGINT)
        process.wait(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode != 0  # interrupted, not finished
    assert "KeyboardInterrupt" in (tmp_path / "stderr.txt").read_text()
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    files = sorted(f for f in os.listdir(bag) if f.endswith(".mcap"))
    assert sorted(info["relative_file_paths"]) == files and len(files) >= 2
    messages, _ = read_with_rosbags(str(bag))
    assert len(messages["/joint_states"]) == sum(
        t["message_count"]
        for t in info["topics_with_message_count"]
        if t["topic_metadata"]["name"] == "/joint_states"
    )


def test_a_body_contact_slave_records_its_contacts_as_markers(tmp_path):
    """The proximal-contact run's slave touches its box through BodyContact: the bag draws each
    contact as a red segment ending at the point (visualization_msgs/Marker, LINE_LIST), and
    both readers decode it."""
    from continuum_drake.experiments.proximal_contact import (
        ProximalContactStudy,
        proximal_contact_config,
    )

    bag = str(tmp_path / "bag")
    config = proximal_contact_config("direct", ProximalContactStudy())
    config = replace(
        config, duration=2.5, recording=RecordingConfig(bag, rate=20.0, stamp_origin="zero")
    )
    run = simulate_teleoperation(config)
    for read in (read_with_rosbags, read_with_mcap):
        messages, types = read(bag)
        assert types["/slave/contacts"] == rt.MARKER
        last = messages["/slave/contacts"][-1][1]
        assert last.type == rt.LINE_LIST and last.header.frame_id == "world"
        count = int(run.signals["contact_count"][-1, 0])
        assert count >= 1 and len(last.points) == 2 * count
        end = last.points[1]
        points = run.signals["contact_points"][-1].reshape(-1, 3)
        assert min(np.linalg.norm(points[:count] - [end.x, end.y, end.z], axis=1)) < 0.05
