"""Contact along the whole body, demonstrated (docs/contact.md): the Tendril pressed into a wall
and curled round a cylinder by constant base-side torques, with ``contact.BodyContact`` on its
external forces; ``ContactDemo`` holds the settings of ``diagrams/contact.py``."""

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from continuum_drake.contact import AddBodyContact, ContactScene, ObstacleConfig, surface_scene
from continuum_drake.data.run_recording import AddRunRecorder
from continuum_drake.pcc import PccPlant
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


__all__ = ["DEMO_SCENES", "ContactDemo", "contact_demo", "demo_scene", "plane_as_box"]
