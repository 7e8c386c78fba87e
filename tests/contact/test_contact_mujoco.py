"""BodyContact's contacts against MuJoCo's collision detection on the MJCF twin given the same
capsules and obstacles (an independent engine)."""

import mujoco
import numpy as np
import pytest

from continuum_drake.contact import BodyContact, ContactParams, ContactScene, ObstacleConfig
from continuum_drake.contact.mujoco_twin import to_mjcf_with_contact
from continuum_drake.pcc.multibody_chain import multibody_projection
from continuum_drake.tendons import TendrilConfig

MODEL = TendrilConfig().model()  # base placement: body seg{j}'s frame at segment j's base


def _mujoco_with(scene):
    """The MJCF twin with a capsule per link (robot-robot pairs off) and the scene's
    obstacles, contacts on (``to_mjcf_with_contact``)."""
    return mujoco.MjModel.from_xml_string(to_mjcf_with_contact(MODEL, scene))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_contact_points_and_depths_agree_with_mujoco(seed):
    rng = np.random.default_rng(seed)
    scene = ContactScene(
        [
            ObstacleConfig(
                "box", "box", [0.1, 0.3, 0.2], position=[0.06, 0.0, 0.35], rpy=[0.0, 0.3, 0.2]
            ),
            ObstacleConfig("ball", "sphere", [0.05], position=[-0.05, 0.02, 0.8]),
        ],
        ContactParams(self_contact=False),
    )
    ours = BodyContact(MODEL, scene)
    mj = _mujoco_with(scene)
    data = mujoco.MjData(mj)
    P, p0 = multibody_projection(MODEL)
    compared = 0
    for _ in range(6):
        q = MODEL.constant_curvature(rng.uniform(-0.4, 0.4, 2 * MODEL.num_sections))
        context = ours.CreateDefaultContext()
        ours.GetInputPort("state").FixValue(context, np.concatenate([q, 0 * q]))
        mine = ours.contacts(context)
        data.qpos[:] = P @ q + p0
        mujoco.mj_forward(mj, data)
        # MuJoCo may give a capsule and a box two contacts (its ends); Drake's signed distance
        # gives each pair its deepest point: compare that, per pair of geometries.
        pairs = {}
        for k in range(data.ncon):
            contact = data.contact[k]
            if contact.dist < 0:
                pairs.setdefault((contact.geom1, contact.geom2), []).append(contact)
        assert len(mine) == len(pairs)
        for group in pairs.values():
            deepest = min(group, key=lambda c: c.dist)
            closest = min(mine, key=lambda c: np.linalg.norm(c.point - deepest.pos))
            assert closest.penetration == pytest.approx(-deepest.dist, abs=2e-5)
            if len(group) == 1:
                assert np.linalg.norm(closest.point - deepest.pos) < 2e-4
                # MuJoCo's frame[0:3] is the normal between the two; ours pushes the robot out.
                assert abs(abs(closest.normal @ deepest.frame[:3]) - 1.0) < 1e-3
            compared += 1
    assert compared > 0


def test_the_twin_refuses_a_mesh():
    scene = ContactScene([ObstacleConfig("m", "mesh", [1.0], mesh="part.obj")])
    with pytest.raises(ValueError, match="not 'mesh'"):
        to_mjcf_with_contact(MODEL, scene)
