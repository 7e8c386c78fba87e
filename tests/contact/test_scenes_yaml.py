"""The named scenes (``contact.SCENES``) as YAML files (diagrams/scenes/): each loads into the
scene its function builds, none overlaps the straight OctArm, and the grasp scene is the grasp
study's."""

import os
from dataclasses import replace

import numpy as np
import pytest

from continuum_drake.config_io import load_config
from continuum_drake.contact import SCENES, BodyContact, ContactScene
from continuum_drake.experiments.contact import GraspStudy, grasp_setup
from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel

FOLDER = os.path.join(os.path.dirname(__file__), "..", "..", "diagrams", "scenes")


@pytest.mark.parametrize("name", sorted(SCENES))
def test_the_yaml_file_is_the_named_scene(name):
    scene = load_config(ContactScene, filename=os.path.join(FOLDER, f"{name}.yaml"))
    assert scene == SCENES[name]()


@pytest.mark.parametrize("name", sorted(SCENES))
def test_no_scene_overlaps_the_straight_octarm(name):
    model = PccModel(OCTARM, 2, extensible=True)
    scene = SCENES[name]()
    fixed = ContactScene([replace(o, movable=False) for o in scene.obstacles], scene.params)
    contact = BodyContact(model, fixed)
    context = contact.CreateDefaultContext()
    contact.GetInputPort("state").FixValue(
        context, np.concatenate([model.rest_q, 0 * model.rest_q])
    )
    assert all(c.penetration < 1e-6 for c in contact.contacts(context)), name


def test_the_grasp_scene_is_the_grasp_studys():
    (study,) = grasp_setup(GraspStudy())[1].obstacles
    (named,) = SCENES["grasp"]().obstacles
    assert named.size[0] == pytest.approx(study.size[0], abs=1e-3)
    assert named.position == pytest.approx(study.position, abs=1e-3)
    assert (named.rpy, named.friction, named.movable) == (study.rpy, study.friction, True)
