"""URDF of the PCC chain (the SDF's rigid-body system without universal joints) and the Jones
visual model of 2.3.2: both load in Drake and yourdfpy, and their frames are the models'."""

import io

import numpy as np
import pytest
import yourdfpy
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from continuum_drake import kinematics
from continuum_drake.kinematics import allen_to_jones_joint_positions, jones_joint_positions
from continuum_drake.multibody import (
    JONES_JOINTS,
    jones_joint_names,
    jones_section_urdf,
    to_jones_urdf,
    to_urdf,
)
from continuum_drake.params import OCTARM, OCTARM_CH3, SectionParams
from continuum_drake.pcc.model import PccModel
from continuum_drake.pcc.multibody_chain import (
    JOINT_LIMIT,
    multibody_projection,
    parse_plant,
    segment_end_offset,
)

TOLERANCE = 1e-10

# 1-3 sections, 1-4 segments per section, extensible and not.
CASES = [
    (OCTARM[:1], 1, True),
    (OCTARM_CH3[:1], 4, False),
    (OCTARM_CH3, 2, False),
    (OCTARM[:2], 3, True),
    (OCTARM, 4, True),
    (OCTARM, 1, False),
    (OCTARM_CH3, 3, False, "midpoint"),
    (OCTARM[:2], 2, True, "midpoint"),
]
CASE_IDS = [
    f"{len(c[0])}sec-{c[1]}seg-{'ext' if c[2] else 'fixed'}{'-mid' if len(c) > 3 else ''}"
    for c in CASES
]


def case_model(case):
    sections, n, extensible, *placement = case
    return PccModel(sections, n, extensible=extensible, joint_placement=(placement or ["base"])[0])


def urdf_plant(text, gravity=None, time_step=0.0):
    plant = MultibodyPlant(time_step)
    Parser(plant).AddModelsFromString(text, "urdf")
    if gravity is not None:
        plant.mutable_gravity_field().set_gravity_vector(gravity)
    plant.Finalize()
    return plant


def load_yourdfpy(text, tmp_path=None):
    if tmp_path is None:
        return yourdfpy.URDF.load(io.StringIO(text))
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return yourdfpy.URDF.load(str(path))


def random_q(model, rng, scale=0.6):
    q = model.default_q()
    for j in range(model.num_segments):
        q[model.u_index[j]], q[model.v_index[j]] = rng.uniform(-scale, scale, 2)
    for i, k in enumerate(model.s_index):
        if k >= 0:
            q[k] = rng.uniform(model.sections[i].s_min, model.sections[i].s_max)
    return q


def drake_pose(plant, context, frame):
    return plant.CalcRelativeTransform(
        context, plant.world_frame(), plant.GetFrameByName(frame)
    ).GetAsMatrix4()


def set_yourdfpy(robot, names, positions):
    """``robot.update_cfg`` by way of a distant configuration: trimesh's scene graph, under
    yourdfpy, drops an update that moves a joint's transform by less than 1e-8 (elementwise),
    which would leave the previous configuration's frames in place."""
    robot.update_cfg(dict(zip(names, np.asarray(positions) + 0.5)))
    robot.update_cfg(dict(zip(names, positions)))


# ---------------------------------------------------------------------------- to_urdf
@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_urdf_loads_in_drake_and_yourdfpy_with_the_sdf_joints(case, tmp_path):
    model = case_model(case)
    extensible = model.extensible
    text = to_urdf(model)
    urdf, sdf = urdf_plant(text), parse_plant(model, MultibodyPlant(0.0))
    P, _ = multibody_projection(model)
    assert urdf.num_positions() == sdf.num_positions() == urdf.num_velocities() == P.shape[0]
    assert urdf.num_actuators() == 0
    for j in range(model.num_segments):
        universal = sdf.GetJointByName(f"uv{j}")
        u, v = urdf.GetJointByName(f"u{j}"), urdf.GetJointByName(f"v{j}")
        assert (u.type_name(), v.type_name()) == ("revolute", "revolute")
        assert (u.position_start(), v.position_start()) == (
            universal.position_start(),
            universal.position_start() + 1,
        )
        assert u.default_damping() == v.default_damping() == universal.default_damping_vector()[0]
        for joint in (u, v):
            assert (
                joint.position_lower_limits()[0] == -JOINT_LIMIT
                and joint.position_upper_limits()[0] == JOINT_LIMIT
            )
        if extensible:
            s_urdf, s_sdf = urdf.GetJointByName(f"s{j}"), sdf.GetJointByName(f"s{j}")
            assert (
                s_urdf.type_name() == "prismatic"
                and s_urdf.position_start() == s_sdf.position_start()
            )
            np.testing.assert_allclose(
                s_urdf.position_lower_limits(), s_sdf.position_lower_limits(), rtol=1e-15
            )
            np.testing.assert_allclose(
                s_urdf.position_upper_limits(), s_sdf.position_upper_limits(), rtol=1e-15
            )
        body = urdf.GetBodyByName(f"seg{j}")
        mass = model.body_mass[model.body_segment == j][
            -1
        ]  # the segment, or its half after the joint
        assert body.default_mass() == sdf.GetBodyByName(f"seg{j}").default_mass() == mass
    assert urdf.GetBodyByName("tip").default_mass() == 0.0
    assert urdf.GetBodyByName("cross0").default_mass() == 0.0
    first = (
        "low0" if model.joint_placement == "midpoint" else "world"
    )  # the half below the first joint
    assert urdf.GetJointByName("u0").parent_body().name() == first
    robot = load_yourdfpy(text, tmp_path)
    assert robot.validate() and robot.base_link == "world"
    axes = ("a" if extensible and model.joint_placement == "midpoint" else "") + (
        "uvs" if extensible else "uv"
    )
    expected = [f"{axis}{j}" for j in range(model.num_segments) for axis in axes]
    assert robot.actuated_joint_names == expected


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_urdf_plant_has_the_sdf_plants_mass_matrix_and_dynamics(case):
    """The same rigid-body system: equal M(q) and, with joint damping and gravity, equal
    accelerations (the massless links between joints do not upset Drake's forward dynamics)."""
    model = case_model(case)
    sections, n = model.sections, model.segments_per_section
    urdf = urdf_plant(to_urdf(model), model.gravity)
    sdf = parse_plant(model, MultibodyPlant(0.0))
    P, p0 = multibody_projection(model)
    rng = np.random.default_rng(len(sections) * 10 + n)
    contexts = urdf.CreateDefaultContext(), sdf.CreateDefaultContext()
    for _ in range(3):
        q_mbp = P @ random_q(model, rng) + p0
        v = rng.normal(size=P.shape[0])
        results = []
        for plant, context in zip((urdf, sdf), contexts):
            plant.SetPositions(context, q_mbp)
            plant.SetVelocities(context, v)
            results.append(
                (plant.CalcMassMatrix(context), plant.EvalTimeDerivatives(context).CopyToVector())
            )
        np.testing.assert_allclose(results[0][0], results[1][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(results[0][1], results[1][1], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_tip_frame_in_drake_and_yourdfpy_is_the_pcc_models_tip(case):
    model = case_model(case)
    n = model.segments_per_section
    text = to_urdf(model)
    plant, robot = urdf_plant(text), load_yourdfpy(text)
    context = plant.CreateDefaultContext()
    P, p0 = multibody_projection(model)
    names = [
        plant.get_joint(i).name()
        for i in plant.GetJointIndices()
        if plant.get_joint(i).num_positions()
    ]
    assert names == robot.actuated_joint_names  # the same coordinate order in both tools
    rng = np.random.default_rng(7 + n)
    configurations = [(model.default_q(), TOLERANCE)] + [
        (random_q(model, rng), TOLERANCE) for _ in range(4)
    ]
    configurations.append(
        (random_q(model, rng, scale=1e-9), 1e-8)
    )  # see test_jones_urdf_section_ends...
    for q, yourdfpy_tolerance in configurations:
        expected = model.segment_transforms(q)[-1]
        q_mbp = P @ q + p0
        plant.SetPositions(context, q_mbp)
        np.testing.assert_allclose(
            drake_pose(plant, context, "tip"), expected, rtol=0, atol=TOLERANCE
        )
        set_yourdfpy(robot, names, q_mbp)
        np.testing.assert_allclose(
            robot.get_transform("tip", "world"), expected, rtol=0, atol=yourdfpy_tolerance
        )
        offsets = segment_end_offset(model)
        for j, pose in enumerate(model.segment_transforms(q)):  # every segment's end frame
            end = drake_pose(plant, context, f"seg{j}") @ np.array(
                [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, offsets[j]], [0, 0, 0, 1]]
            )
            np.testing.assert_allclose(end, pose, rtol=0, atol=TOLERANCE)


def test_urdf_geometry_registers_with_scene_graph():
    model = PccModel(OCTARM, 2, extensible=True)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModelsFromString(to_urdf(model), "urdf")
    Parser(plant).AddModelsFromString(to_jones_urdf(model), "urdf")
    plant.Finalize()
    # One visual and one collision cylinder per segment, one disk per Jones section.
    assert (
        scene_graph.model_inspector().num_geometries()
        == 2 * model.num_segments + model.num_sections
    )


def test_urdf_without_joint_damping_and_with_a_velocity_limit():
    model = PccModel(OCTARM_CH3, 2)
    plant = urdf_plant(to_urdf(model, name="arm", joint_damping=False, velocity_limit=3.0))
    assert all(
        plant.GetJointByName(f"{a}{j}").default_damping() == 0.0 for a in "uv" for j in range(4)
    )
    assert plant.GetJointByName("u0").velocity_upper_limits()[0] == 3.0
    assert plant.GetModelInstanceName(plant.GetJointByName("u0").model_instance()) == "arm"
    assert to_urdf(model, joint_damping=True) == to_urdf(model)


# ---------------------------------------------------------------------------- Jones model
def jones_chain_transform(values):
    """Rz(phi) Ry(theta/2) Tz(chord) Ry(theta/2) Rz(-phi), written out independently."""

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def ry(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])

    tz = np.eye(4)
    tz[2, 3] = values[2]
    return rz(values[0]) @ ry(values[1]) @ tz @ ry(values[3]) @ rz(values[4])


@pytest.mark.parametrize("kappa", [0.0, 1e-12, -1e-7, 1e-3, 2.0, 9.0, -5.0, 30.0])
def test_jones_joint_positions_rebuild_the_jones_transform(kappa):
    s = 0.21
    for phi in (0.0, 0.7, -2.9, np.pi):
        values = jones_joint_positions(s, kappa, phi)
        assert (
            values.shape == (5,)
            and values[0] == phi
            and values[4] == -phi
            and values[1] == values[3] == s * kappa / 2
        )
        chord = s if kappa == 0 else 2 * np.sin(s * kappa / 2) / kappa
        assert abs(values[2] - chord) <= 1e-15
        np.testing.assert_allclose(
            jones_chain_transform(values),
            kinematics.jones_transform(s, kappa, phi),
            rtol=0,
            atol=1e-14,
        )


def test_allen_to_jones_joint_positions_is_the_conversion_of_table_2_1():
    rng = np.random.default_rng(3)
    for u, v, s in [(0.0, 0.0, 0.2), (1e-13, -2e-13, 0.2)] + [
        tuple(rng.uniform(-2, 2, 2)) + (0.15,) for _ in range(5)
    ]:
        via_jones = jones_joint_positions(*kinematics.allen_to_jones(u, v, s))
        np.testing.assert_allclose(
            allen_to_jones_joint_positions(u, v, s), via_jones, rtol=0, atol=1e-15
        )
        np.testing.assert_allclose(
            jones_chain_transform(via_jones),
            kinematics.allen_transform(u, v, s),
            rtol=0,
            atol=1e-14,
        )


def random_sections_q(sections, rng, near_straight=False):
    rows = []
    for section in sections:
        scale = 1e-9 if near_straight else 1.5
        u, v = rng.uniform(-scale, scale, 2)
        low, high = (
            (section.s_min, section.s_max)
            if section.extensible
            else (section.length, section.length)
        )
        rows.append((u, v, rng.uniform(low, high)))
    return np.array(rows)


@pytest.mark.parametrize("sections", [OCTARM[:1], OCTARM_CH3, OCTARM], ids=["1sec", "2sec", "3sec"])
def test_jones_urdf_section_ends_are_the_constant_curvature_transforms(sections, tmp_path):
    """Drake's and yourdfpy's frames ``sec{i}_end`` equal ``kinematics.section_transforms``
    (the Allen form composed over sections), also for straight and near-straight sections."""
    text = to_jones_urdf(sections)
    plant, robot = urdf_plant(text), load_yourdfpy(text, tmp_path)
    context = plant.CreateDefaultContext()
    names = jones_joint_names(len(sections))
    assert robot.validate() and robot.actuated_joint_names == names
    assert [
        plant.get_joint(i).name()
        for i in plant.GetJointIndices()
        if plant.get_joint(i).num_positions()
    ] == names
    assert all(
        plant.GetJointByName(f"sec{i}_{joint}").position_start() == 5 * i + k
        for i in range(len(sections))
        for k, joint in enumerate(JONES_JOINTS)
    )
    rng = np.random.default_rng(len(sections))
    straight = random_sections_q(sections, rng)
    straight[:, :2] = 0.0
    # (q, yourdfpy's tolerance): trimesh's scene graph, under yourdfpy, treats a joint transform
    # within 1e-8 of the identity as the identity, so a bend of 1e-9 rad is lost there.
    configurations = [(random_sections_q(sections, rng), TOLERANCE) for _ in range(4)]
    configurations += [
        (straight, TOLERANCE),
        (random_sections_q(sections, rng, near_straight=True), 1e-8),
    ]
    for q, yourdfpy_tolerance in configurations:
        joints = np.concatenate([allen_to_jones_joint_positions(u, v, s) for u, v, s in q])
        plant.SetPositions(context, joints)
        set_yourdfpy(robot, names, joints)
        expected = kinematics.section_transforms(q)
        for i, pose in enumerate(expected):
            np.testing.assert_allclose(
                drake_pose(plant, context, f"sec{i}_end"), pose, rtol=0, atol=TOLERANCE
            )
            np.testing.assert_allclose(
                robot.get_transform(f"sec{i}_end", "world"), pose, rtol=0, atol=yourdfpy_tolerance
            )
        np.testing.assert_allclose(
            drake_pose(plant, context, "tip"), expected[-1], rtol=0, atol=TOLERANCE
        )


def test_jones_urdf_limits_admit_every_converted_state():
    section = OCTARM[0]
    plant = urdf_plant(to_jones_urdf([section]))
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    for u, v, s in [
        (0.0, 0.0, section.s_min),
        (-3.0, 4.0, section.s_max),
        (0.0, -6.28, section.s_min),
    ]:
        joints = allen_to_jones_joint_positions(u, v, s)
        assert np.all(lower <= joints) and np.all(joints <= upper)
    assert upper[2] == section.s_max and lower[2] == 0.0
    fixed = urdf_plant(to_jones_urdf(OCTARM_CH3[:1]))
    assert fixed.GetPositionUpperLimits()[2] == OCTARM_CH3[0].length


def test_jones_urdf_from_a_model_equals_from_its_sections():
    model = PccModel(OCTARM, 2, extensible=True)
    assert to_jones_urdf(model) == to_jones_urdf(list(OCTARM))
    fragment = jones_section_urdf(OCTARM[1], index=1, parent="sec0_end")
    assert fragment in to_jones_urdf(OCTARM)


# ---------------------------------------------------------------------------- bad arguments
@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: to_urdf(OCTARM), "model"),
        (lambda: to_urdf(PccModel(OCTARM_CH3), name=""), "name"),
        (lambda: to_urdf(PccModel(OCTARM_CH3), name='a"b'), "name"),
        (lambda: to_urdf(PccModel(OCTARM_CH3), name=3), "name"),
        (lambda: to_urdf(PccModel(OCTARM_CH3), joint_damping="no"), "joint_damping"),
        (lambda: to_urdf(PccModel(OCTARM_CH3), velocity_limit=0.0), "velocity_limit"),
        (lambda: to_urdf(PccModel(OCTARM_CH3), velocity_limit=float("inf")), "velocity_limit"),
        (lambda: to_jones_urdf([]), "sections"),
        (lambda: to_jones_urdf(OCTARM[0]), "sections"),
        (lambda: to_jones_urdf([OCTARM[0], "x"]), "sections"),
        (lambda: to_jones_urdf(OCTARM, name="two words"), "name"),
        (lambda: jones_section_urdf({"mass": 1.0}), "section"),
        (lambda: jones_section_urdf(OCTARM[0], index=-1), "index"),
        (lambda: jones_section_urdf(OCTARM[0], index=1.0), "index"),
        (lambda: jones_section_urdf(OCTARM[0], parent="<x>"), "parent"),
        (lambda: jones_joint_names(0), "num_sections"),
        (lambda: jones_joint_positions(0.0, 1.0, 0.0), "s"),
        (lambda: jones_joint_positions(0.2, float("nan"), 0.0), "kappa"),
        (lambda: jones_joint_positions(0.2, 1.0, "up"), "phi"),
        (lambda: jones_joint_positions(0.2, 1e200, 0.0), "kappa"),
        (lambda: allen_to_jones_joint_positions(0.1, 0.2, -1.0), "s"),
        (lambda: allen_to_jones_joint_positions(None, 0.2, 0.2), "u"),
        (lambda: allen_to_jones_joint_positions(0.1, 1e300, 0.2), "v"),
    ],
)
def test_bad_arguments_raise_value_errors_naming_them(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_a_custom_section_builds_both_urdfs():
    section = SectionParams(
        mass=0.1,
        length=0.3,
        radius=0.01,
        k_u=1,
        k_v=2,
        b_u=0.1,
        b_v=0.2,
        d=0.005,
        s_min=0.25,
        s_max=0.4,
        k_s=100.0,
        b_s=1.0,
    )
    model = PccModel([section, section], 3, extensible=True)
    assert (
        urdf_plant(to_urdf(model)).num_positions() == multibody_projection(model)[0].shape[0] == 18
    )
    assert urdf_plant(to_jones_urdf(model)).num_positions() == 10


def test_jones_joint_positions_are_scalar_generic_and_smooth_at_the_straight_section():
    from pydrake.autodiffutils import AutoDiffXd
    from pydrake.symbolic import Variable

    s = 0.2
    values = jones_joint_positions(s, AutoDiffXd(0.0, [1.0]), AutoDiffXd(0.4, [0.0]))
    # d theta/2 / d kappa = s/2; the chord s (1 - (s kappa)^2 / 24 + ...) is flat at kappa = 0.
    assert [v.derivatives()[0] for v in values] == [0.0, s / 2, 0.0, s / 2, 0.0] and values[
        2
    ].value() == s
    kappa = Variable("kappa")
    chord = jones_joint_positions(s, kappa, 0.3)[2]
    for value in (0.0, 1e-3, 4.0):
        assert abs(chord.Evaluate({kappa: value}) - jones_joint_positions(s, value, 0.3)[2]) < 1e-15


@pytest.mark.parametrize(
    "extensible, placement",
    [(False, "base"), (True, "base"), (False, "midpoint"), (True, "midpoint")],
)
def test_mujoco_loads_the_urdf_and_its_dynamics_are_the_mjcf_models(extensible, placement):
    """MuJoCo's URDF loader takes to_urdf's model (its massless links bounded to 1e-9 kg), and
    its joint accelerations equal those of to_mjcf's model (tested against Drake in
    tests/test_mjcf.py) with the springs and dampers the URDF lacks switched off."""
    mujoco = pytest.importorskip("mujoco")
    from continuum_drake.multibody import to_mjcf
    from continuum_drake.params import OCTARM, OCTARM_CH3

    sections = OCTARM if extensible else OCTARM_CH3
    model = PccModel(sections, 2, extensible=extensible, joint_placement=placement)
    urdf = mujoco.MjModel.from_xml_string(to_urdf(model, joint_damping=False))
    mjcf = mujoco.MjModel.from_xml_string(to_mjcf(model))
    mjcf.jnt_stiffness[:] = 0.0
    mjcf.dof_damping[:] = 0.0
    urdf.opt.gravity[:] = mjcf.opt.gravity  # URDF holds no gravity: the model's, as MJCF writes it
    # The PCC model has no self-contact (Drake's plant filters it; MJCF disables contact): the
    # overlapping cylinders of neighbouring segments would push apart in MuJoCo.
    urdf.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert urdf.nq == mjcf.nq == urdf.nv
    rng = np.random.default_rng(4)
    for _ in range(3):
        q, qd = rng.uniform(-0.3, 0.3, urdf.nq), rng.uniform(-0.5, 0.5, urdf.nv)
        accelerations = []
        for mj in (urdf, mjcf):
            data = mujoco.MjData(mj)
            data.qpos[:], data.qvel[:] = (
                q * (mj.jnt_type != 2) * 1.0 + q * 0.01 * (mj.jnt_type == 2),
                qd,
            )
            mujoco.mj_forward(mj, data)
            accelerations.append(data.qacc.copy())
        np.testing.assert_allclose(accelerations[0], accelerations[1], rtol=1e-6, atol=1e-6)
