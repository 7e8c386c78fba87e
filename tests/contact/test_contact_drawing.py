"""The contacts in Meshcat: the scene's obstacles and an arrow per contact, in the teleoperation
replay (diagrams/teleoperation.py) of a run whose slave touches through ``BodyContact``."""

from dataclasses import replace

import msgpack
import numpy as np
import pytest
from scripts import load_script

from continuum_drake.contact import wrap_scene
from continuum_drake.experiments.proximal_contact import (
    ProximalContactStudy,
    proximal_contact_config,
)
from continuum_drake.teleop import simulate_teleoperation
from continuum_drake.visualization import MeshcatContactDrawer, offline_meshcat

teleoperation = load_script("teleoperation")


def test_the_drawer_shows_an_arrow_per_contact():
    meshcat = offline_meshcat()
    scene = wrap_scene()
    drawer = MeshcatContactDrawer(meshcat, scene, metres_per_newton=0.02)
    assert meshcat.HasPath("contact/obstacles/cylinder")
    slots = 3 * scene.params.max_contacts
    points, forces = np.zeros(slots), np.zeros(slots)
    points[:3], forces[:3] = [0.05, 0.0, 0.25], [-2.0, 0.0, 0.0]
    drawer.draw(points, forces, 1.0)
    matrix = np.array(msgpack.unpackb(meshcat._GetPackedTransform("contact/force0"))["matrix"])
    X = matrix.reshape(4, 4).T  # column major
    length = msgpack.unpackb(meshcat._GetPackedProperty("contact/force0", "scale"))["value"][2]
    assert length == pytest.approx(0.04)  # 2 N at 0.02 m/N
    # The shaft lies along the force and ends at the contact point.
    assert X[:3, 2] @ np.array([-1.0, 0.0, 0.0]) == pytest.approx(1.0)
    assert X[:3, 3] + 0.5 * length * X[:3, 2] == pytest.approx(points[:3])
    shown = msgpack.unpackb(meshcat._GetPackedProperty("contact/force1", "visible"))["value"]
    assert shown is False


def test_the_teleoperation_replay_draws_the_contacts(tmp_path):
    config = proximal_contact_config("direct", ProximalContactStudy())
    result = simulate_teleoperation(replace(config, duration=2.5))
    assert result.signals["contact_count"].max() >= 1
    assert result.signals["contact_points"].shape[1] == 3 * config.body_contact.params.max_contacts
    path, meshcat = tmp_path / "replay.html", offline_meshcat()
    teleoperation.write_replay(result, str(path), meshcat)
    assert meshcat.HasPath("slave/contact/force0")
    assert meshcat.HasPath("slave/contact/obstacles/distal_box")
    assert path.read_text().startswith("<!DOCTYPE html>")
