"""The ROS 2 message types a recording holds (docs/data.md): their definitions (``msgdef``, from
rosbags' type store of ROS 2 Humble, plus the project's own ``continuum_drake_msgs``), their
type hashes, and the messages as dictionaries (``joint_state``, ``wrench_stamped``,
``tf_message``, ``string_message``, ``named_vector``, ``line_list_marker``) that ``data.cdr``
encodes."""

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from pydrake.math import RigidTransform
from rosbags.typesys.store import Typestore

NAMED_VECTOR = "continuum_drake_msgs/msg/NamedVector"
"""The project's own signals: a stamped vector whose entries carry names and units."""

NAMED_VECTOR_DEFINITION = """\
# A signal of continuum_drake (a model-mediated model, a watchdog, pressures, ...): one value
# per named entry, each in the unit of units[i] ("" when dimensionless).
std_msgs/Header header
string[] names
string[] units
float64[] values
"""

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"
MARKER = "visualization_msgs/msg/Marker"

TYPES = (JOINT_STATE, WRENCH_STAMPED, TF_MESSAGE, STRING, NAMED_VECTOR, MARKER)
"""Every message type a recording may hold."""


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """rosbags' type store of ROS 2 Humble with ``continuum_drake_msgs`` registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(NAMED_VECTOR_DEFINITION, NAMED_VECTOR))
    return store


@lru_cache(maxsize=None)
def msgdef(typename: str) -> str:
    """The ROS 2 message definition of ``typename`` with its dependencies (the ``ros2msg``
    schema an MCAP file carries)."""
    if typename not in TYPES:
        raise ValueError(f"typename must be one of {TYPES}, got {typename!r}")
    return typestore().generate_msgdef(typename, ros_version=2)[0]


@lru_cache(maxsize=None)
def type_hash(typename: str) -> str:
    """The type's RIHS01 hash (rosbag2 version 9's ``type_description_hash``)."""
    if typename not in TYPES:
        raise ValueError(f"typename must be one of {TYPES}, got {typename!r}")
    return typestore().hash_rihs01(typename)


def stamp(nanoseconds: int) -> dict:
    """builtin_interfaces/Time of a time [ns since the epoch]."""
    nanoseconds = int(nanoseconds)
    return {"sec": nanoseconds // 1_000_000_000, "nanosec": nanoseconds % 1_000_000_000}


def header(nanoseconds: int, frame_id: str = "") -> dict:
    """std_msgs/Header."""
    return {"stamp": stamp(nanoseconds), "frame_id": frame_id}


def _floats(values) -> list:
    return [float(v) for v in np.ravel(values)]


def joint_state(
    nanoseconds: int,
    names: Sequence[str],
    position: Sequence[float],
    velocity: Sequence[float] = (),
    effort: Sequence[float] = (),
) -> dict:
    """sensor_msgs/JointState: positions [rad or m], velocities, efforts [N m or N]."""
    return {
        "header": header(nanoseconds),
        "name": list(names),
        "position": _floats(position),
        "velocity": _floats(velocity),
        "effort": _floats(effort),
    }


def wrench_stamped(
    nanoseconds: int, frame_id: str, force: Sequence[float], torque: Sequence[float]
) -> dict:
    """geometry_msgs/WrenchStamped: ``force`` [N] and ``torque`` [N m] in ``frame_id``."""
    f, t = _floats(force), _floats(torque)
    return {
        "header": header(nanoseconds, frame_id),
        "wrench": {
            "force": {"x": f[0], "y": f[1], "z": f[2]},
            "torque": {"x": t[0], "y": t[1], "z": t[2]},
        },
    }


def transform_stamped(nanoseconds: int, parent: str, child: str, X: RigidTransform) -> dict:
    """geometry_msgs/TransformStamped of the Drake ``RigidTransform`` ``X`` (child in parent)."""
    p = X.translation()
    q = X.rotation().ToQuaternion()
    return {
        "header": header(nanoseconds, parent),
        "child_frame_id": child,
        "transform": {
            "translation": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
            "rotation": {"x": q.x(), "y": q.y(), "z": q.z(), "w": q.w()},
        },
    }


def tf_message(transforms: Sequence[dict]) -> dict:
    """tf2_msgs/TFMessage of ``transform_stamped`` dictionaries."""
    return {"transforms": list(transforms)}


def string_message(text: str) -> dict:
    """std_msgs/String."""
    return {"data": str(text)}


def named_vector(
    nanoseconds: int, names: Sequence[str], units: Sequence[str], values: Sequence[float]
) -> dict:
    """continuum_drake_msgs/NamedVector."""
    values = _floats(values)
    if not (len(names) == len(units) == len(values)):
        raise ValueError(
            f"names, units and values must have one entry each, got {len(names)}, "
            f"{len(units)} and {len(values)}"
        )
    return {
        "header": header(nanoseconds),
        "names": list(names),
        "units": list(units),
        "values": values,
    }


LINE_LIST = 5
"""visualization_msgs/Marker's type LINE_LIST: each pair of points a segment."""


def line_list_marker(
    nanoseconds: int,
    frame_id: str,
    ns: str,
    marker_id: int,
    points: Sequence[Sequence[float]],
    width: float,
    rgba: Sequence[float],
) -> dict:
    """visualization_msgs/Marker of type LINE_LIST: ``points`` (2K x 3 [m] in ``frame_id``, each
    pair a segment), lines ``width`` [m] wide in colour ``rgba`` (0-1), identity pose, forever."""
    r, g, b, a = (float(c) for c in rgba)
    return {
        "header": header(nanoseconds, frame_id),
        "ns": ns,
        "id": int(marker_id),
        "type": LINE_LIST,
        "action": 0,
        "pose": {
            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
        "scale": {"x": float(width), "y": 0.0, "z": 0.0},
        "color": {"r": r, "g": g, "b": b, "a": a},
        "lifetime": {"sec": 0, "nanosec": 0},
        "frame_locked": False,
        "points": [{"x": float(p[0]), "y": float(p[1]), "z": float(p[2])} for p in points],
        "colors": [],
        "texture_resource": "",
        "texture": {"header": header(0), "format": "", "data": b""},
        "uv_coordinates": [],
        "text": "",
        "mesh_resource": "",
        "mesh_file": {"filename": "", "data": b""},
        "mesh_use_embedded_materials": False,
    }


__all__ = [
    "JOINT_STATE",
    "LINE_LIST",
    "MARKER",
    "NAMED_VECTOR",
    "NAMED_VECTOR_DEFINITION",
    "STRING",
    "TF_MESSAGE",
    "TYPES",
    "WRENCH_STAMPED",
    "header",
    "joint_state",
    "line_list_marker",
    "msgdef",
    "named_vector",
    "stamp",
    "string_message",
    "tf_message",
    "transform_stamped",
    "type_hash",
    "typestore",
    "wrench_stamped",
]
