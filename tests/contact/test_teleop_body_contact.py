"""The teleoperation slave touching through ``BodyContact``: experiment 3's plane as a Drake box
(``plane_as_box``), the plane and the box summed, and the configuration in YAML."""

from dataclasses import replace

import numpy as np
import pytest

from continuum_drake.config_io import load_config, save_config
from continuum_drake.contact import BodyContact, ContactScene, ObstacleConfig, surface_scene
from continuum_drake.experiments.contact import plane_as_box
from continuum_drake.experiments.teleoperation import experiment_config, run_config
from continuum_drake.slave import SurfaceParams
from continuum_drake.teleop import MakeTeleoperation, TeleopConfig


def test_surface_scene_places_the_face_behind_the_plane():
    scene = surface_scene(SurfaceParams(point=[0.0, 0.0, 0.0], normal=[-1.0, 0.0, 0.0]), 0.05)
    (box,) = scene.obstacles
    # Its face towards the robot lies at x = 0.05, and it is frictionless with the plane's law.
    assert box.position[0] - box.size[0] / 2 == pytest.approx(0.05)
    assert box.friction == 0.0
    # The plane's law k d + b dd/dt: linear damping, no Hunt-Crossley term.
    assert scene.params.stiffness == 3000.0
    assert scene.params.damping == 30.0 and scene.params.dissipation == 0.0
    with pytest.raises(ValueError, match="since or until"):
        surface_scene(SurfaceParams(since=1.0))
    with pytest.raises(ValueError, match="normal must lie along an axis"):
        surface_scene(SurfaceParams(normal=[0.6, 0.8, 0.0]))


def test_experiment_3_through_body_contact_feels_the_plane():
    """One sweep of experiment 3 with the plane as a box: the slave leans on it, and the
    operator feels it in the plane's direction (the plane's own run is within 1 deg)."""
    config = plane_as_box(experiment_config("unknown_obstacle", 0.1, duration=10.0))
    assert config.surface is None and isinstance(config.body_contact, ContactScene)
    run = run_config(config)
    assert run.summary["max_contact_force_N"] > 1.0
    assert run.summary["obstacle_direction_error_deg"] < 15.0
    assert run.summary["contact_force_fraction"] > 0.7
    assert np.all(np.isfinite(run.signals["slave_state"]))


def test_plane_and_box_sum():
    base = experiment_config("unknown_obstacle", 0.1, duration=0.5)
    config = replace(base, body_contact=plane_as_box(base).body_contact)
    diagram = MakeTeleoperation(config)
    systems = {s.get_name(): s for s in diagram.GetSystems()}
    assert {"surface", "body_contact", "surfaces"} <= set(systems)
    assert isinstance(systems["body_contact"], BodyContact)
    # Bent towards +x, the robot presses into both: the sum is the plane's plus the box's.
    context = diagram.CreateDefaultContext()
    plant = systems["octarm"]
    model = plant.model
    q = model.constant_curvature(np.array([[0.0, 0.3], [0.0, 0.3], [0.0, 0.3]]))
    plant.set_configuration(plant.GetMyMutableContextFromRoot(context), q)

    def value(name, port):
        system = systems[name]
        return system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(context))

    plane, box = value("surface", "contact_force")[0], value("body_contact", "contact_force")[0]
    assert plane > 0.0 and box > 0.0
    assert value("surfaces", "contact_force")[0] == pytest.approx(plane + box)
    assert value("surfaces", "generalized_force") == pytest.approx(
        value("surface", "generalized_force") + value("body_contact", "generalized_force")
    )


def test_body_contact_round_trips_yaml():
    config = plane_as_box(experiment_config("unknown_obstacle", 0.1))
    loaded = load_config(TeleopConfig, data=save_config(config))
    assert loaded.body_contact == config.body_contact
    with pytest.raises(ValueError, match="body_contact"):
        TeleopConfig(body_contact="plane")
    moving = ContactScene([ObstacleConfig(movable=True)])
    with pytest.raises(ValueError, match="body_contact: obstacles .* movable"):
        TeleopConfig(body_contact=moving)


def test_the_linear_analysis_refuses_body_contact():
    from continuum_drake.analysis.direct import analysis_config, linearize_teleoperation

    config = replace(analysis_config(), body_contact=ContactScene())
    with pytest.raises(ValueError, match="body_contact"):
        linearize_teleoperation(config)
