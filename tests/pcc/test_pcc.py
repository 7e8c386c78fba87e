"""PCC model (Ch. 3.2): Euler-Lagrange vs Newton-Euler vs Drake's MultibodyPlant."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from continuum_drake.params import OCTARM, OCTARM_CH3
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.pcc.multibody_chain import (
    JointSprings,
    internal_plant,
    make_multibody_diagram,
    multibody_projection,
    to_sdf,
)

THREE_SECTIONS = (OCTARM_CH3[0], OCTARM_CH3[0], OCTARM_CH3[1])


def random_state(model, seed, scale=0.4):
    rng = np.random.default_rng(seed)
    q = model.default_q() + scale * rng.standard_normal(model.nq)
    if model.extensible:
        q[model.s_index] = model.rest_q[model.s_index] * (
            1 + 0.1 * rng.uniform(-1, 1, model.num_sections)
        )
    return q, rng.standard_normal(model.nq), rng.standard_normal(model.nq)


def diagram_accelerations(model, q, qd, tau):
    """Accelerations of make_multibody_diagram (springs through JointSprings)."""
    diagram, plant = make_multibody_diagram(model)
    context = diagram.CreateDefaultContext()
    P, p0 = multibody_projection(model)
    plant.SetPositionsAndVelocities(
        plant.GetMyMutableContextFromRoot(context), np.concatenate([P @ q + p0, P @ qd])
    )
    if not model.extensible:
        diagram.GetInputPort("tau").FixValue(context, tau)
        return diagram.EvalTimeDerivatives(context).CopyToVector()[model.nq :]
    # Shared arc length: project the full chain onto q_full = B q (constant B).
    diagram.GetInputPort("tau").FixValue(context, np.zeros(plant.num_velocities()))
    pc = plant.GetMyContextFromRoot(context)
    springs = diagram.GetSubsystemByName("joint_springs")
    spring_force = springs.get_output_port(0).Eval(springs.GetMyContextFromRoot(context))
    M = P.T @ plant.CalcMassMatrix(pc) @ P
    rhs = (
        P.T @ (plant.CalcGravityGeneralizedForces(pc) - plant.CalcBiasTerm(pc) + spring_force) + tau
    )
    # The SDF's joint damping acts on the full velocities, joint by joint in velocity order.
    joints = sorted(
        (plant.get_joint(i) for i in plant.GetJointIndices()),
        key=lambda joint: joint.velocity_start(),
    )
    damping = np.concatenate(
        [joint.default_damping_vector() for joint in joints if joint.num_velocities()]
    )
    rhs = rhs - P.T @ (damping * (P @ qd))
    return np.linalg.solve(M, rhs)


def assert_plant_matches_multibody(model, seeds, scale):
    """Every PccPlant dynamics option gives make_multibody_diagram's accelerations to 1e-8."""
    for seed in range(seeds):
        q, qd, tau = random_state(model, seed, scale)
        reference = diagram_accelerations(model, q, qd, tau)
        for dynamics in ("multibody", "newton_euler", "euler_lagrange"):
            plant = PccPlant(model, dynamics)
            context = plant.CreateDefaultContext()
            plant.set_configuration(context, q, qd)
            plant.GetInputPort("tau").FixValue(context, tau)
            qdd = plant.EvalTimeDerivatives(context).CopyToVector()[model.nq :]
            assert np.abs(qdd - reference).max() <= 1e-8 * np.abs(reference).max(), dynamics


PLACEMENTS = ("base", "midpoint")


@pytest.mark.parametrize("placement", PLACEMENTS)
@pytest.mark.parametrize(
    "sections", [OCTARM_CH3[:1], OCTARM_CH3, THREE_SECTIONS], ids=["1sec", "2sec", "3sec"]
)
@pytest.mark.parametrize("segments", [1, 2, 4])
def test_accelerations_match_multibody_plant(sections, segments, placement):
    assert_plant_matches_multibody(
        PccModel(sections, segments, joint_placement=placement), seeds=3, scale=0.4
    )


@pytest.mark.parametrize("placement", PLACEMENTS)
@pytest.mark.parametrize("segments", [1, 2, 4])
def test_extensible_accelerations_match_projected_prismatic_chain(segments, placement):
    model = PccModel(OCTARM, segments, extensible=True, joint_placement=placement)
    assert_plant_matches_multibody(model, seeds=2, scale=0.3)


@pytest.mark.parametrize(
    "model",
    [
        PccModel(OCTARM_CH3),
        PccModel(OCTARM_CH3, 3),
        PccModel(OCTARM, extensible=True),
        PccModel(OCTARM_CH3, 3, joint_placement="midpoint"),
        PccModel(OCTARM, extensible=True, joint_placement="midpoint"),
    ],
    ids=["2x2", "2x3", "3x2ext", "2x3mid", "3x2extmid"],
)
def test_euler_lagrange_equals_newton_euler(model):
    for seed in range(5):
        q, qd, qdd = random_state(model, seed)
        el = (
            model.mass_matrix(q) @ qdd
            + model.coriolis_matrix(q, qd) @ qd
            + model.gravity_forces(q)
            + model.elastic_forces(q)
            + model.damping_forces(qd)
        )
        ne = model.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(el, ne, atol=1e-12 * max(1.0, np.abs(ne).max()))


@pytest.mark.parametrize("placement", PLACEMENTS)
def test_mass_matrix_matches_drake_and_is_spd(placement):
    model = PccModel(THREE_SECTIONS, 2, joint_placement=placement)
    plant = internal_plant(model)
    context = plant.CreateDefaultContext()
    for seed in range(5):
        q, _, _ = random_state(model, seed, scale=1.0)
        M = model.mass_matrix(q)
        plant.SetPositions(context, q)
        np.testing.assert_allclose(M, plant.CalcMassMatrix(context), atol=1e-14)
        np.testing.assert_allclose(M, M.T, atol=1e-16)
        assert np.linalg.eigvalsh(M).min() > 0
        np.testing.assert_allclose(
            model.gravity_forces(q), -plant.CalcGravityGeneralizedForces(context), atol=1e-13
        )


@pytest.mark.parametrize("placement", PLACEMENTS)
def test_analytic_mass_matrix_derivatives_match_autodiff(placement):
    model = PccModel(OCTARM, 2, extensible=True, joint_placement=placement)
    q, _, _ = random_state(model, 7)
    M_ad = model.mass_matrix(InitializeAutoDiff(q).ravel())
    grad = np.array(
        [
            [ExtractGradient(np.array([M_ad[i, j]]))[0] for j in range(model.nq)]
            for i in range(model.nq)
        ]
    )
    D = model.mass_matrix_derivatives(q)
    np.testing.assert_allclose(D, np.moveaxis(grad, 2, 0), atol=1e-13)


def test_mdot_minus_2c_is_skew_symmetric():
    for model in (
        PccModel(OCTARM_CH3),
        PccModel(OCTARM, extensible=True),
        PccModel(OCTARM, extensible=True, joint_placement="midpoint"),
    ):
        for seed in range(3):
            q, qd, _ = random_state(model, seed, scale=0.8)
            Mdot = np.tensordot(qd, model.mass_matrix_derivatives(q), axes=(0, 0))
            N = Mdot - 2 * model.coriolis_matrix(q, qd)
            np.testing.assert_allclose(N, -N.T, atol=1e-13)


def test_autodiff_scalars_flow_through_the_model():
    model = PccModel(OCTARM_CH3)
    q, qd, tau = random_state(model, 3)
    x = InitializeAutoDiff(np.concatenate([q, qd])).ravel()
    qdd = model.forward_dynamics(x[:8], x[8:], tau)
    np.testing.assert_allclose(
        ExtractValue(qdd).ravel(), model.forward_dynamics(q, qd, tau), atol=1e-12
    )
    h = 1e-6
    fd = (
        model.forward_dynamics(q + h * np.eye(8)[2], qd, tau)
        - model.forward_dynamics(q - h * np.eye(8)[2], qd, tau)
    ) / (2 * h)
    np.testing.assert_allclose(ExtractGradient(qdd)[:, 2], fd, rtol=1e-6)
    C = model.coriolis_matrix(x[:8], x[8:])
    np.testing.assert_allclose(ExtractValue(C), model.coriolis_matrix(q, qd), atol=1e-14)


def test_zero_gravity_straight_pose_is_equilibrium_and_hanging_bend_costs_energy():
    hanging = PccModel(OCTARM_CH3)
    q = np.zeros(8)
    np.testing.assert_allclose(hanging.gravity_forces(q), 0.0, atol=1e-15)
    bent = np.zeros(8)
    bent[[1, 3]] = 0.3
    # Hanging (eq. 3.51): bending raises the centre of mass, potential energy grows.
    assert hanging.potential_energy(bent) > hanging.potential_energy(q)
    upright = PccModel(OCTARM_CH3, gravity=(0, 0, -9.81))
    assert upright.potential_energy(bent) - upright.elastic_forces(
        bent
    ) @ bent / 2 < upright.potential_energy(q)


@pytest.mark.parametrize("placement", PLACEMENTS)
def test_stiffness_scaling_keeps_section_stiffness(placement):
    for n in (1, 2, 4, 8):
        model = PccModel(OCTARM_CH3, n, gravity=(0, 0, 0), joint_placement=placement)
        # A pure moment tau on every joint (the same moment through each joint of a chain)
        # bends the section by tau / K_section with K_section = k / 2 of Table 3.1.
        tau = np.zeros(model.nq)
        tau[model.u_index[:n]] = 1.0
        q = tau / np.where(model.stiffness > 0, model.stiffness, 1.0)
        bend = model.section_bends(q)[0, 0]
        assert bend == pytest.approx(1.0 / (OCTARM_CH3[0].k_u / 2.0))


def test_sdf_is_in_the_style_of_2_3_1():
    model = PccModel(OCTARM_CH3)
    sdf = to_sdf(model)
    assert sdf.count('type="universal"') == 4
    assert sdf.count("<cylinder>") == 8  # visual and collision per segment
    assert "<xyz>1 0 0</xyz>" in sdf and "<xyz>0 1 0</xyz>" in sdf
    assert "<damping>0.59999999999999998</damping>" in sdf or "<damping>0.6</damping>" in sdf
    ext = to_sdf(PccModel(OCTARM, extensible=True))
    assert ext.count('type="prismatic"') == 6


def test_joint_springs_output():
    springs = JointSprings([2.0, 3.0], damping=[0.5, 0.0], rest=[0.1, 0.0])
    context = springs.CreateDefaultContext()
    springs.get_input_port(0).FixValue(context, [0.3, -1.0, 2.0, 4.0])
    np.testing.assert_allclose(springs.get_output_port(0).Eval(context), [-2.0 * 0.2 - 1.0, 3.0])
    with pytest.raises(ValueError, match="damping"):
        JointSprings([1.0, 1.0], damping=[1.0])


def test_model_validation():
    with pytest.raises(ValueError, match="sections"):
        PccModel([])
    with pytest.raises(ValueError, match="segments_per_section"):
        PccModel(OCTARM_CH3, 0)
    with pytest.raises(ValueError, match="gravity"):
        PccModel(OCTARM_CH3, gravity=(0, 0))
    with pytest.raises(ValueError, match="extensible"):
        PccModel(OCTARM_CH3, extensible=True)
    model = PccModel(OCTARM_CH3)
    with pytest.raises(ValueError, match="q must have shape"):
        model.mass_matrix(np.zeros(3))
    with pytest.raises(ValueError, match="qd must be finite"):
        model.coriolis_matrix(np.zeros(8), np.full(8, np.nan))
    with pytest.raises(ValueError, match="method"):
        model.forward_dynamics(np.zeros(8), np.zeros(8), np.zeros(8), method="rk4")
