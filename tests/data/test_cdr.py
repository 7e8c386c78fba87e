"""The recorder's CDR encoder (``data.cdr``) against mcap-ros2-support's general one, byte for
byte, on random messages of every type a recording holds (odd string lengths and empty arrays
included, which move the alignment)."""

import numpy as np
import pytest
from mcap_ros2._dynamic import serialize_dynamic
from pydrake.math import RigidTransform, RollPitchYaw

from continuum_drake.data import cdr
from continuum_drake.data import ros_types as rt


def _name(rng):
    return "".join(rng.choice(list("abcdefghij_/"), size=rng.integers(0, 9)))


def _messages(rng):
    t = int(rng.integers(0, 2**31 - 1)) * 1_000_000_000 + int(rng.integers(0, 10**9))
    n = int(rng.integers(0, 5))
    names = [_name(rng) for _ in range(n)]
    X = RigidTransform(RollPitchYaw(rng.normal(size=3)), rng.normal(size=3))
    yield rt.JOINT_STATE, rt.joint_state(t, names, rng.normal(size=n), rng.normal(size=n))
    yield rt.JOINT_STATE, rt.joint_state(t, names, rng.normal(size=n), (), rng.normal(size=n))
    yield (
        rt.WRENCH_STAMPED,
        rt.wrench_stamped(t, _name(rng), rng.normal(size=3), rng.normal(size=3)),
    )
    transforms = [rt.transform_stamped(t, _name(rng), _name(rng), X) for _ in range(n)]
    yield rt.TF_MESSAGE, rt.tf_message(transforms)
    yield rt.STRING, rt.string_message(_name(rng) * int(rng.integers(0, 40)))
    yield (
        rt.NAMED_VECTOR,
        rt.named_vector(t, names, [_name(rng) for _ in names], rng.normal(size=n)),
    )
    points = rng.normal(size=(2 * n, 3))
    marker = rt.line_list_marker(t, _name(rng), _name(rng), n, points, 0.01, rng.random(4))
    marker["colors"] = [{"r": 0.1, "g": 0.2, "b": 0.3, "a": 1.0}] * int(rng.integers(0, 3))
    marker["frame_locked"] = bool(rng.integers(0, 2))
    marker["text"] = _name(rng)
    marker["uv_coordinates"] = [{"u": 0.25, "v": 0.5}] * int(rng.integers(0, 3))
    marker["texture"]["data"] = bytes(rng.integers(0, 256, size=int(rng.integers(0, 7))))
    marker["mesh_file"] = {"filename": _name(rng), "data": bytes(int(rng.integers(0, 5)))}
    marker["mesh_use_embedded_materials"] = bool(rng.integers(0, 2))
    yield rt.MARKER, marker


@pytest.mark.parametrize("seed", range(20))
def test_the_encoder_writes_the_bytes_mcap_ros2_writes(seed):
    rng = np.random.default_rng(seed)
    for typename, message in _messages(rng):
        reference = serialize_dynamic(typename, rt.msgdef(typename))[typename](message)
        assert cdr.encode(typename, message) == bytes(reference), typename


def test_an_unknown_type_is_named():
    with pytest.raises(ValueError, match="typename"):
        cdr.encode("std_msgs/msg/Float64", {"data": 1.0})
