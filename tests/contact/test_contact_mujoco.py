"""BodyContact's contacts against MuJoCo's collision detection on the MJCF twin given the same
capsules and obstacles (an independent engine)."""

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from continuum_drake.contact import BodyContact, ContactParams, ContactScene, ObstacleConfig
from continuum_drake.multibody import to_mjcf
from continuum_drake.pcc.multibody_chain import chain_links, multibody_projection
from continuum_drake.tendons import TendrilConfig

MODEL = TendrilConfig().model()  # base placement: body seg{j}'s frame at segment j's base


def _mujoco_with(scene):
    """The MJCF twin with a capsule per link (robot-robot pairs off) and the scene's boxes and
    spheres, contacts on."""
    root = ET.fromstring(to_mjcf(MODEL))
    root.find("option").remove(root.find("option").find("flag"))
    root.find("compiler").set("eulerseq", "XYZ")  # Drake's roll-pitch-yaw: about fixed axes
    bodies = {b.get("name"): b for b in root.iter("body")}
    for link in chain_links(MODEL):
        length, centre, r, _ = link["cylinder"]
        low, high = centre - length / 2, centre + length / 2
        ET.SubElement(
            bodies[link["name"]],
            "geom",
            type="capsule",
            fromto=f"0 0 {low:.17g} 0 0 {high:.17g}",
            size=f"{r:.17g}",
            contype="1",
            conaffinity="2",
        )
    world = root.find("worldbody")
    for o in scene.obstacles:
        kind = {"box": "box", "sphere": "sphere"}[o.shape]
        size = [s / 2 for s in o.size] if kind == "box" else o.size
        ET.SubElement(
            world,
            "geom",
            name=o.name,
            type=kind,
            size=" ".join(f"{s:.17g}" for s in size),
            pos=" ".join(f"{p:.17g}" for p in o.position),
            euler=" ".join(f"{a:.17g}" for a in o.rpy),
            contype="2",
            conaffinity="1",
        )
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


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
