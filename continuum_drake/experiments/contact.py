"""Contact along the whole body, demonstrated (docs/contact.md): the Tendril pressed into a wall
and curled round a cylinder by constant base-side torques, with ``contact.BodyContact`` on its
external forces; ``ContactDemo`` holds the settings of ``diagrams/contact.py``."""

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from continuum_drake.contact import (
    AddBodyContact,
    BodyContact,
    ContactParams,
    ContactScene,
    ObstacleConfig,
    surface_scene,
)
from continuum_drake.contact.mujoco_twin import to_mjcf_with_contact
from continuum_drake.contact.statics import static_contact_equilibrium
from continuum_drake.data.run_recording import AddRunRecorder
from continuum_drake.params import NO_GRAVITY
from continuum_drake.pcc import PccPlant
from continuum_drake.pcc.model import PccModel
from continuum_drake.robot import RobotConfig
from continuum_drake.simulation import run_diagram
from continuum_drake.teleop import TeleopConfig
from continuum_drake.teleop.octarm_slave import slave_model
from continuum_drake.tendons import TendrilConfig
from continuum_drake.validation import require_choice, require_fields, require_positive

DEMO_SCENES = ("wall", "wrap")
"""``contact_demo``'s scenes."""


def demo_scene(name: str) -> ContactScene:
    """The Tendril's demonstration scenes: "wall", a box face 0.1 m beside the straight robot
    (x = 0.1 m); "wrap", a cylinder of 8 cm radius along y whose surface passes 1 cm beside the
    straight robot's middle section (its axis at x = 0.098 m, z = 0.75 m)."""
    require_choice("scene", name, DEMO_SCENES)
    if name == "wall":
        return ContactScene(
            [ObstacleConfig("wall", "box", [0.1, 0.4, 1.4], position=[0.15, 0.0, 0.7])]
        )
    cylinder = ObstacleConfig(
        "cylinder",
        "cylinder",
        [0.08, 0.3],
        position=[0.098, 0.0, 0.75],
        rpy=[math.pi / 2, 0.0, 0.0],
        friction=0.5,
    )
    return ContactScene([cylinder])


@dataclass
class ContactDemo:
    """Settings of ``diagrams/contact.py``."""

    scenes: list[str] = field(default_factory=lambda: list(DEMO_SCENES))
    """``DEMO_SCENES`` to run."""
    torque: float = 0.04
    """The torque about y on every joint of the pressing sections [N m] (towards +x)."""
    duration: float = 10.0
    """Simulated time [s]."""
    time_step: float = 0.002
    """The plant's step [s]."""
    quick: bool = False

    def __post_init__(self) -> None:
        require_fields(self)
        if not self.scenes:
            raise ValueError(f"scenes must name at least one of {DEMO_SCENES}")
        for name in self.scenes:
            require_choice("scenes", name, DEMO_SCENES)
        for name in ("torque", "duration", "time_step"):
            require_positive(name, getattr(self, name))

    @classmethod
    def quick_demo(cls) -> "ContactDemo":
        """Both scenes for 2 s."""
        return cls(duration=2.0, quick=True)


def contact_demo(scene_name: str, demo: ContactDemo = ContactDemo()) -> dict[str, Any]:
    """The Tendril (no gravity) with ``BodyContact`` in ``demo_scene(scene_name)``, every v
    joint of the sections that press ("wall": the proximal; "wrap": the two distal) pushed by
    ``demo.torque`` [N m] towards +x, from straight and still, for ``demo.duration`` [s].
    Returns {"times" [s], "backbone" (S + 1, 3) [m] at the end, "contacts" (the final
    ``contact.Contact`` list), "total_force" (T) [N], "contact_count" (T), "max_force_N",
    "final_speed" (the largest joint rate at the end) and "static_residual" (the largest entry
    of the final static balance of springs, torques and contact [N m]), "real_time_factor"}."""
    config = TendrilConfig()
    model = config.model()
    scene = demo_scene(scene_name)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("tendril", PccPlant(model, time_step=demo.time_step))
    contact = AddBodyContact(builder, plant, scene)
    torque = np.zeros(model.nq)
    pressing = [0] if scene_name == "wall" else list(range(1, model.num_sections))
    for j in range(model.num_segments):
        if model.segment_section[j] in pressing:
            torque[model.v_index[j]] = demo.torque
    source = builder.AddNamedSystem("torque", ConstantVectorSource(torque))
    builder.Connect(source.get_output_port(), plant.GetInputPort("tau"))
    builder.Connect(
        contact.GetOutputPort("generalized_force"), plant.GetInputPort("external_forces")
    )
    AddRunRecorder(
        builder,
        f"contact_{scene_name}",
        model,
        plant.GetOutputPort("state"),
        {
            "contact_points": contact.GetOutputPort("contact_points"),
            "contact_forces": contact.GetOutputPort("contact_forces"),
        },
    )
    logs = {
        name: LogVectorOutput(contact.GetOutputPort(name), builder, 0.01)
        for name in ("contact_force", "contact_count")
    }
    run = run_diagram(builder.Build(), demo.duration)
    root = run.simulator.get_context()
    x = plant.GetOutputPort("state").Eval(plant.GetMyContextFromRoot(root))
    c = contact.GetMyContextFromRoot(root)
    contacts = contact.contacts(c)
    tau_contact = contact.GetOutputPort("generalized_force").Eval(c)
    q = x[: model.nq]
    data = {name: log.FindLog(root).data()[0] for name, log in logs.items()}
    return {
        "times": logs["contact_force"].FindLog(root).sample_times(),
        "backbone": model.backbone_points(q),
        "radius": float(model.segment_radius[0]),
        "scene": scene,
        "contacts": contacts,
        "total_force": data["contact_force"],
        "contact_count": data["contact_count"],
        "max_force_N": float(max((np.linalg.norm(k.force) for k in contacts), default=0.0)),
        "final_speed": float(np.abs(x[model.nq :]).max()),
        "static_residual": float(np.abs(model.static_residual(q, torque + tau_contact)).max()),
        "real_time_factor": run.real_time_factor,
    }


def octarm_wrap_model() -> PccModel:
    """The OctArm of ``wrap_equilibrium_vs_mujoco``: 3 sections x 4 segments, inextensible
    (MuJoCo's twin then has the PCC's coordinates), no gravity."""
    return RobotConfig(segments_per_section=4).model(list(NO_GRAVITY), extensible=False)


def wrap_equilibrium_vs_mujoco(
    torque: float = 2.0,
    radius: float = 0.03,
    height: float = 0.30,
    stiffness: float = 2.0e5,
    settle: float = 60.0,
) -> dict[str, Any]:
    """The OctArm (``octarm_wrap_model``) wrapped round a frictionless horizontal cylinder of
    ``radius`` [m] (along y, its surface 1 cm beside the straight distal section, its axis at
    z = ``height`` [m]) by ``torque`` [N m] on every v joint of the middle and distal sections,
    at rest: ``static_contact_equilibrium`` with ``BodyContact`` (``stiffness`` [N/m]) against
    MuJoCo's twin (``to_mjcf_with_contact``, stiff contacts, implicit integration at 1 ms with 5x
    joint damping) run from straight until its joints are still (|qd| < 1e-6 rad/s) or
    ``settle`` [s]. Returns {"q_drake", "q_mujoco" (nq) [rad], "error_rad" (the largest
    difference), "residual" [N m], "contacts_drake", "contacts_mujoco" (the touching link
    names), "forces_drake" [N], "mujoco_speed" [rad/s] at the end, "backbone_drake",
    "backbone_mujoco" (S + 1, 3) [m], "scene"}."""
    import mujoco

    for name, value in (("torque", torque), ("radius", radius), ("stiffness", stiffness)):
        require_positive(name, value)
    require_positive("settle", settle)
    model = octarm_wrap_model()
    cylinder = ObstacleConfig(
        "cylinder",
        "cylinder",
        [radius, 0.4],
        position=[radius + float(model.segment_radius[-1]) + 0.01, 0.0, height],
        rpy=[math.pi / 2, 0.0, 0.0],
        friction=0.0,
    )
    scene = ContactScene([cylinder], ContactParams(stiffness=stiffness, self_contact=False))
    contact = BodyContact(model, scene)
    tau = np.zeros(model.nq)
    for j in range(model.num_segments):
        if model.segment_section[j] >= 1:
            tau[model.v_index[j]] = torque
    q_drake, residual = static_contact_equilibrium(contact, tau)
    context = contact.CreateDefaultContext()
    contact.GetInputPort("state").FixValue(context, np.concatenate([q_drake, 0 * q_drake]))
    ours = contact.contacts(context)

    mj = mujoco.MjModel.from_xml_string(to_mjcf_with_contact(model, scene, damping_scale=5.0))
    mj.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    mj.opt.timestep = 1e-3
    data = mujoco.MjData(mj)
    data.qfrc_applied[:] = tau
    for _ in range(int(settle / mj.opt.timestep)):
        mujoco.mj_step(mj, data)
        if data.time > 1.0 and np.abs(data.qvel).max() < 1e-6:
            break
    q_mujoco = data.qpos.copy()
    theirs = sorted(
        {
            mj.geom(data.contact[k].geom1).name.removeprefix("capsule_")
            for k in range(data.ncon)
            if data.contact[k].dist < 0
        }
    )
    return {
        "q_drake": q_drake,
        "q_mujoco": q_mujoco,
        "error_rad": float(np.abs(q_drake - q_mujoco).max()),
        "residual": residual,
        "contacts_drake": sorted(c.body for c in ours),
        "contacts_mujoco": theirs,
        "forces_drake": [float(np.linalg.norm(c.force)) for c in ours],
        "mujoco_speed": float(np.abs(data.qvel).max()),
        "backbone_drake": model.backbone_points(q_drake),
        "backbone_mujoco": model.backbone_points(q_mujoco),
        "scene": scene,
        "model": model,
    }


def plane_as_box(config: TeleopConfig) -> TeleopConfig:
    """``config`` with its plane (``surface``, e.g. experiment 3's) given instead as a Drake box
    touched by the whole body (``body_contact``, ``contact.surface_scene``): the box's face lies
    the slave's largest segment radius behind the plane, so the straight robot touches both
    alike."""
    if config.surface is None or config.extra_surfaces:
        raise ValueError("config: plane_as_box needs exactly one surface")
    radius = float(slave_model(config).segment_radius.max())
    scene = surface_scene(config.surface, offset=radius)
    return replace(config, surface=None, body_contact=scene)


__all__ = [
    "DEMO_SCENES",
    "ContactDemo",
    "contact_demo",
    "demo_scene",
    "octarm_wrap_model",
    "plane_as_box",
    "wrap_equilibrium_vs_mujoco",
]
