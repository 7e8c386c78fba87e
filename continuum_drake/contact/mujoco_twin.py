"""The MJCF twin (``multibody.to_mjcf``) given ``BodyContact``'s capsules and a scene's obstacles:
MuJoCo as an independent engine for contact (docs/contact.md)."""

import xml.etree.ElementTree as ET

from continuum_drake.contact.scene import ContactScene
from continuum_drake.multibody import to_mjcf
from continuum_drake.pcc.model import PccModel
from continuum_drake.pcc.multibody_chain import chain_links
from continuum_drake.validation import require_positive

MUJOCO_SHAPES = ("box", "sphere", "cylinder", "capsule")
"""The obstacle shapes the twin writes (MuJoCo's meshes would need the files' conversion)."""


def _numbers(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in values)


def to_mjcf_with_contact(
    model: PccModel,
    scene: ContactScene,
    solref_time: float = 0.005,
    impedance: float = 0.99,
    damping_scale: float = 1.0,
) -> str:
    """MJCF of ``model`` with a capsule per link (``to_sdf(collision="capsule")``'s), the
    ``scene``'s obstacles fixed in the world and contacts on between the robot and them only
    (robot-robot pairs off). Each obstacle's friction is its ``friction`` (MuJoCo ``condim`` 1,
    frictionless, when it is 0). The contacts are stiff: ``solref`` (``solref_time`` [s], damping
    ratio 1) and ``solimp`` (``impedance``, ``impedance``, 1 mm). ``damping_scale`` multiplies the
    joints' damping (a static study's faster settling). ValueError on a mesh obstacle."""
    require_positive("solref_time", solref_time)
    require_positive("damping_scale", damping_scale)
    if not 0.0 < impedance < 1.0:
        raise ValueError(f"impedance must be in (0, 1), got {impedance!r}")
    root = ET.fromstring(to_mjcf(model))
    option = root.find("option")
    option.remove(option.find("flag"))
    root.find("compiler").set("eulerseq", "XYZ")  # Drake's roll-pitch-yaw: about fixed axes
    for joint in root.iter("joint"):
        joint.set("damping", f"{float(joint.get('damping')) * damping_scale:.17g}")
    bodies = {b.get("name"): b for b in root.iter("body")}
    contact = {"solref": _numbers([solref_time, 1.0]), "solimp": _numbers([impedance] * 2 + [1e-3])}
    for link in chain_links(model):
        if link["cylinder"] is None:
            continue
        length, centre, r, _ = link["cylinder"]
        ET.SubElement(
            bodies[link["name"]],
            "geom",
            name=f"capsule_{link['name']}",
            type="capsule",
            fromto=_numbers([0, 0, centre - length / 2, 0, 0, centre + length / 2]),
            size=_numbers([r]),
            contype="1",
            conaffinity="2",
            **contact,
        )
    world = root.find("worldbody")
    for o in scene.obstacles:
        if o.shape not in MUJOCO_SHAPES:
            raise ValueError(
                f"obstacle {o.name!r}: the MuJoCo twin writes {MUJOCO_SHAPES}, not {o.shape!r}"
            )
        if o.shape == "box":
            size = [s / 2 for s in o.size]
        elif o.shape in ("cylinder", "capsule"):
            size = [o.size[0], o.size[1] / 2]
        else:
            size = o.size
        ET.SubElement(
            world,
            "geom",
            name=o.name,
            type=o.shape,
            size=_numbers(size),
            pos=_numbers(o.position),
            euler=_numbers(o.rpy),
            contype="2",
            conaffinity="1",
            condim="1" if o.friction == 0.0 else "3",
            friction=_numbers([max(o.friction, 1e-6), 0.005, 0.0001]),
            **contact,
        )
    return ET.tostring(root, encoding="unicode")


__all__ = ["MUJOCO_SHAPES", "to_mjcf_with_contact"]
