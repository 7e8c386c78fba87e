"""``continuum-drake identify``: a bag written by rosbags itself (its own rosbag2 writer, as a
lab's recorder would) from a simulated run whose stiffness and damping are off from the nominal
model is identified back to those parameters within their confidence intervals; the fitted
robot loads as a configuration."""

import json
from dataclasses import replace

import numpy as np
import pytest
from synthetic_log import multisine_log

from continuum_drake.config_io import load_config, save_config
from continuum_drake.data.bag_identification import BagMapping, read_bag_log
from continuum_drake.params import OCTARM_CH3
from continuum_drake.pcc import PccModel
from continuum_drake.robot import RobotConfig, SectionConfig
from continuum_drake.tools.cli import main

TRUE_SECTIONS = tuple(
    replace(s, k_u=1.2 * s.k_u, k_v=0.85 * s.k_v, b_u=1.3 * s.b_u, b_v=0.9 * s.b_v)
    for s in OCTARM_CH3
)
"""The lab's robot: its stiffness and damping 15-30 % off the nominal model's."""

SCALE = 1.1
"""The torque that acts is 1.1 x the commanded one."""


def write_lab_bag(path, times, q, tau, names):
    """The run as a lab would record it, with rosbags' own writer: /joint_states positions with
    0.05 mrad of noise, /commands efforts, stamped from 2026-01-01."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    JointState = store.types["sensor_msgs/msg/JointState"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    noisy = q + np.random.default_rng(1).normal(0.0, 5e-5, q.shape)
    origin = 1_767_225_600_000_000_000
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        state = writer.add_connection("/joint_states", JointState.__msgtype__, typestore=store)
        command = writer.add_connection("/commands", JointState.__msgtype__, typestore=store)
        for t, position, effort in zip(times, noisy, tau):
            stamp = origin + int(round(t * 1e9))
            header = Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="")
            for connection, values, field in ((state, position, "p"), (command, effort, "e")):
                message = JointState(
                    header=header,
                    name=list(names),
                    position=np.asarray(values if field == "p" else [], dtype=float),
                    velocity=np.zeros(0),
                    effort=np.asarray(values if field == "e" else [], dtype=float),
                )
                writer.write(connection, stamp, store.serialize_cdr(message, message.__msgtype__))


@pytest.fixture(scope="module")
def lab_bag(tmp_path_factory):
    truth = PccModel(TRUE_SECTIONS)
    times, q, tau = multisine_log(truth, 2.0, 2e-3, torque_scale=SCALE, accuracy=1e-5)
    path = tmp_path_factory.mktemp("lab") / "run"
    names = [f"joint_{k}" for k in range(truth.nq)]
    write_lab_bag(path, times, q, tau, names)
    mapping = BagMapping(
        robot=RobotConfig(section_params=[SectionConfig.of(s) for s in OCTARM_CH3]),
        gravity=list(truth.gravity),
        joints=names,
        rate=500.0,
        window=51,
        order=6,
    )
    return path, mapping, (times, q, tau)


def test_the_lab_bag_is_identified_back_to_its_parameters(lab_bag, tmp_path):
    path, mapping, _ = lab_bag
    mapping_file = tmp_path / "mapping.yaml"
    mapping_file.write_text(save_config(mapping))
    out = tmp_path / "fitted"
    status = main(
        ["identify", "--bag", str(path), "--mapping", str(mapping_file), "--out", str(out)]
    )
    assert status == 0
    summary = json.loads((out / "identification.json").read_text())
    for section, fit in zip(TRUE_SECTIONS, summary["sections"]):
        truth = dict(k_u=section.k_u, k_v=section.k_v, b_u=section.b_u, b_v=section.b_v)
        truth["torque_scale"] = SCALE
        for name, value in fit["values"].items():
            half = fit["half_widths"][name]
            assert abs(value - truth[name]) <= half, (name, value, truth[name], half)
            assert half < 0.05 * abs(truth[name]), (name, half)
    robot = load_config(RobotConfig, filename=str(out / "robot.yaml"))
    fitted = robot.sections()
    assert [s.k_u for s in fitted] == pytest.approx([s.k_u for s in TRUE_SECTIONS], rel=0.03)
    assert (out / "fit.png").stat().st_size > 10_000
    assert summary["simulated_rms_q_error"] < 0.2 * summary["recorded_rms_q"]


def test_the_mapping_names_what_the_bag_lacks(lab_bag, tmp_path):
    path, mapping, _ = lab_bag
    with pytest.raises(ValueError, match="topic '/nope' is not in the bag"):
        read_bag_log(str(path), replace(mapping, state_topic="/nope"))
    with pytest.raises(ValueError, match="has no entries"):
        read_bag_log(str(path), replace(mapping, joints=["x"] * len(mapping.joints)))
    with pytest.raises(ValueError, match="joints must name the model's"):
        read_bag_log(str(path), replace(mapping, joints=["joint_0"]))
    with pytest.raises(ValueError, match="does not read as a rosbag2 folder"):
        read_bag_log(str(tmp_path / "missing"), mapping)
    mapping_file = tmp_path / "mapping.yaml"
    mapping_file.write_text(save_config(mapping))
    missing = ["identify", "--bag", str(tmp_path / "missing"), "--mapping", str(mapping_file)]
    assert main([*missing, "--out", str(tmp_path / "out")]) == 2
