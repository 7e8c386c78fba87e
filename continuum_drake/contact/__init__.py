"""Contact along a PCC robot's whole body (docs/contact.md): ``BodyContact`` (a capsule per link
against the obstacles of a ``ContactScene``, and between its own segments, through Drake's
signed-distance queries) and the scenes (``scene``)."""

from continuum_drake.contact.body_contact import AddBodyContact, BodyContact, Contact
from continuum_drake.contact.scene import (
    OBSTACLE_SHAPES,
    SCENES,
    ContactParams,
    ContactScene,
    ObstacleConfig,
    corridor_scene,
    grasp_scene,
    plane_scene,
    surface_contact_params,
    surface_scene,
    wrap_scene,
)

__all__ = [
    "OBSTACLE_SHAPES",
    "SCENES",
    "AddBodyContact",
    "BodyContact",
    "Contact",
    "ContactParams",
    "ContactScene",
    "ObstacleConfig",
    "corridor_scene",
    "grasp_scene",
    "plane_scene",
    "surface_contact_params",
    "surface_scene",
    "wrap_scene",
]
