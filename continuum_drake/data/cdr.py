"""``encode``: the CDR bytes (XCDR1, little endian, as ROS 2 serialises) of the message
dictionaries of ``ros_types``, written field by field for the six types a recording holds: the
hot path of a recording (mcap-ros2-support's general encoder took 7 ms of each 100 Hz tick of a
teleoperation run; docs/data.md). ``tests/data/test_cdr.py`` checks it byte for byte against
mcap-ros2-support's encoder."""

import struct
from functools import lru_cache

import numpy as np

from continuum_drake.data import ros_types

_HEADER = b"\x00\x01\x00\x00"  # CDR_LE encapsulation
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")


class _Writer:
    """CDR fields appended to a bytearray; alignment counts from after the encapsulation."""

    def __init__(self) -> None:
        self.out = bytearray(_HEADER)

    def align(self, n: int) -> None:
        pad = -(len(self.out) - 4) % n
        if pad:
            self.out += b"\x00" * pad

    def u32(self, value: int) -> None:
        self.align(4)
        self.out += _U32.pack(value)

    def string(self, text: str) -> None:
        data = text.encode()
        self.u32(len(data) + 1)
        self.out += data + b"\x00"

    def strings(self, texts) -> None:
        # A topic's names repeat in every message: their bytes are kept (they depend on the
        # offset only modulo 4, the strings' alignment).
        self.out += _string_array(tuple(texts), (len(self.out) - 4) % 4)

    def doubles(self, values, count: bool = True) -> None:
        values = np.asarray(values, dtype="<f8")
        if count:
            self.u32(values.size)
        if values.size:
            self.align(8)
            self.out += values.tobytes()

    def header(self, header: dict) -> None:
        self.align(4)
        self.out += _TIME.pack(header["stamp"]["sec"], header["stamp"]["nanosec"])
        self.string(header["frame_id"])


@lru_cache(maxsize=4096)
def _string_array(texts: tuple, offset: int) -> bytes:
    """The CDR bytes of string[] ``texts`` written at an offset of ``offset`` (mod 4)."""
    writer = _Writer()
    writer.out += b"\x00" * offset
    writer.u32(len(texts))
    for text in texts:
        writer.string(text)
    return bytes(writer.out[4 + offset :])


def _xyz(v: dict) -> list:
    return [v["x"], v["y"], v["z"]]


def _joint_state(w: _Writer, m: dict) -> None:
    w.header(m["header"])
    w.strings(m["name"])
    w.doubles(m["position"])
    w.doubles(m["velocity"])
    w.doubles(m["effort"])


def _wrench_stamped(w: _Writer, m: dict) -> None:
    w.header(m["header"])
    wrench = m["wrench"]
    w.doubles(_xyz(wrench["force"]) + _xyz(wrench["torque"]), count=False)


def _tf_message(w: _Writer, m: dict) -> None:
    w.u32(len(m["transforms"]))
    for t in m["transforms"]:
        w.header(t["header"])
        w.string(t["child_frame_id"])
        r = t["transform"]["rotation"]
        w.doubles(_xyz(t["transform"]["translation"]) + [r["x"], r["y"], r["z"], r["w"]], False)


def _string(w: _Writer, m: dict) -> None:
    w.string(m["data"])


_IDS = struct.Struct("<iii")
_COLOR = struct.Struct("<4f")


def _bytes(w: _Writer, data: bytes) -> None:
    w.u32(len(data))
    w.out += bytes(data)


def _marker(w: _Writer, m: dict) -> None:
    w.header(m["header"])
    w.string(m["ns"])
    w.align(4)
    w.out += _IDS.pack(m["id"], m["type"], m["action"])
    pose = m["pose"]
    q = pose["orientation"]
    w.doubles(_xyz(pose["position"]) + [q["x"], q["y"], q["z"], q["w"]], count=False)
    w.doubles(_xyz(m["scale"]), count=False)
    c = m["color"]
    w.align(4)
    w.out += _COLOR.pack(c["r"], c["g"], c["b"], c["a"])
    w.out += _TIME.pack(m["lifetime"]["sec"], m["lifetime"]["nanosec"])
    w.out += b"\x01" if m["frame_locked"] else b"\x00"
    w.u32(len(m["points"]))
    if m["points"]:
        w.doubles([v for p in m["points"] for v in _xyz(p)], count=False)
    w.u32(len(m["colors"]))
    for c in m["colors"]:
        w.out += _COLOR.pack(c["r"], c["g"], c["b"], c["a"])
    w.string(m["texture_resource"])
    w.header(m["texture"]["header"])
    w.string(m["texture"]["format"])
    _bytes(w, m["texture"]["data"])
    w.u32(len(m["uv_coordinates"]))
    for uv in m["uv_coordinates"]:
        w.out += struct.pack("<2f", uv["u"], uv["v"])
    w.string(m["text"])
    w.string(m["mesh_resource"])
    w.string(m["mesh_file"]["filename"])
    _bytes(w, m["mesh_file"]["data"])
    w.out += b"\x01" if m["mesh_use_embedded_materials"] else b"\x00"


def _named_vector(w: _Writer, m: dict) -> None:
    w.header(m["header"])
    w.strings(m["names"])
    w.strings(m["units"])
    w.doubles(m["values"])


_ENCODERS = {
    ros_types.JOINT_STATE: _joint_state,
    ros_types.WRENCH_STAMPED: _wrench_stamped,
    ros_types.TF_MESSAGE: _tf_message,
    ros_types.STRING: _string,
    ros_types.NAMED_VECTOR: _named_vector,
    ros_types.MARKER: _marker,
}


def encode(typename: str, message: dict) -> bytes:
    """The CDR bytes of ``message`` (a ``ros_types`` dictionary) of type ``typename``."""
    if typename not in _ENCODERS:
        raise ValueError(f"typename must be one of {tuple(_ENCODERS)}, got {typename!r}")
    writer = _Writer()
    _ENCODERS[typename](writer, message)
    return bytes(writer.out)


__all__ = ["encode"]
