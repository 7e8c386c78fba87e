"""Minimum-energy curvature estimator (Ch. 3.3) against plant equilibria and brute force."""

import math

import numpy as np
import pytest
import scipy.optimize
from pydrake.systems.framework import DiagramBuilder

from continuum_drake.estimator import (
    CurvatureEstimator,
    EstimationError,
    MinimumEnergyEstimator,
    estimate_curvature_distribution,
)
from continuum_drake.experiments.pcc_steps import TABLE_3_2, run_experiment
from continuum_drake.params import OCTARM, OCTARM_CH3
from continuum_drake.pcc import PccModel, PccPlant

HANGING = PccModel(OCTARM_CH3)
BENDS = np.array([[0.3, -0.2], [0.5, 0.7]])


@pytest.fixture(scope="module")
def equilibria():
    """Static equilibria of Table 3.2's step experiments (equal torque on a section's joints)."""
    out = {}
    for experiment in TABLE_3_2[:6]:
        model, _, x, _ = run_experiment(experiment)
        out[experiment.number] = x[-1, : model.nq]
    return out


@pytest.mark.parametrize("method", ["sequential", "joint"])
def test_zero_gravity_gives_exactly_constant_curvature(method):
    model = PccModel(OCTARM_CH3, gravity=(0, 0, 0))
    q = estimate_curvature_distribution(model, BENDS, method)
    assert q[0] == q[2] and q[1] == q[3] and q[4] == q[6] and q[5] == q[7]
    np.testing.assert_allclose(q, [0.15, -0.1, 0.15, -0.1, 0.25, 0.35, 0.25, 0.35], atol=1e-15)
    if method == "joint":
        ext = PccModel(OCTARM, 3, extensible=True, gravity=(0, 0, 0))
        bends = np.array([[0.3, 0.0, 0.19], [0.0, -0.6, 0.2], [0.9, 0.3, 0.18]])
        qe = estimate_curvature_distribution(ext, bends, method)
        np.testing.assert_allclose(ext.section_bends(qe), bends, atol=1e-14)
        for i in range(3):
            us = qe[ext.u_index[3 * i : 3 * i + 3]]
            np.testing.assert_allclose(us, us[0], atol=1e-14)


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("method", ["sequential", "joint"])
def test_planar_equal_torque_equilibrium_is_recovered(equilibria, number, method):
    q_true = equilibria[number]
    q = estimate_curvature_distribution(HANGING, HANGING.section_bends(q_true), method)
    assert np.abs(q - q_true).max() < 1e-4
    np.testing.assert_allclose(HANGING.section_bends(q), HANGING.section_bends(q_true), atol=1e-14)


def test_spatial_equilibrium_joint_is_exact_sequential_is_not(equilibria):
    q_true = equilibria[6]  # orthogonal bending planes
    bends = HANGING.section_bends(q_true)
    joint = estimate_curvature_distribution(HANGING, bends, "joint")
    sequential = estimate_curvature_distribution(HANGING, bends, "sequential")
    assert np.abs(joint - q_true).max() < 1e-6
    assert np.abs(sequential - q_true).max() > 1e-3  # the planar assumption 1 costs accuracy here


def test_sequential_split_matches_brute_force_of_its_own_energy():
    """Independent reference: the planar eq. 3.57 energy of one section minimised by Brent."""
    model = PccModel(OCTARM_CH3[1:], gravity=(0, 0, 9.81))  # single distal section, hanging
    U, V = 0.0, 1.1  # bend towards +x in the x-z plane
    q = estimate_curvature_distribution(model, [[U, V]], "sequential")
    m, L, k = model.segment_mass[0], model.segment_rest_length[0], model.stiffness[1]
    g = 9.81
    theta = V

    def energy(a):  # springs + gravity of the two segments' centres (heights along -z)
        c1 = 0.5 * L * math.cos(a)
        c2 = L * math.cos(a) + 0.5 * L * math.cos(theta)
        return 0.5 * k * (a**2 + (theta - a) ** 2) - m * g * (c1 + c2)

    best = scipy.optimize.minimize_scalar(
        energy, bounds=(-1, 2), method="bounded", options={"xatol": 1e-12}
    )
    assert q[1] == pytest.approx(best.x, abs=1e-7)
    assert q[3] == pytest.approx(theta - best.x, abs=1e-7)
    assert q[1] < q[3]  # the proximal joint carries more weight, bends less


def test_joint_matches_constrained_brute_force_on_the_model_potential():
    """Independent reference: SLSQP on PccModel.potential_energy (no Drake) with the constraints."""
    model = PccModel(OCTARM, 2, extensible=True)
    bends = np.array([[0.4, -0.3, 0.2], [-0.2, 0.8, 0.19], [0.6, 0.1, 0.2]])
    q = estimate_curvature_distribution(model, bends, "joint")
    cons = {"type": "eq", "fun": lambda x: (model.section_bends(x) - bends).ravel()}
    x0 = CurvatureEstimator(model, "joint").constant_curvature(bends)
    best = scipy.optimize.minimize(
        model.potential_energy,
        x0,
        jac=lambda x: model.gravity_forces(x) + model.elastic_forces(x),
        constraints=[cons],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert best.success
    assert np.abs(q - best.x).max() < 1e-5
    assert model.potential_energy(q) <= model.potential_energy(best.x) + 1e-10


def test_bad_measurements_raise_naming_the_section():
    estimator = CurvatureEstimator(HANGING, "joint")
    with pytest.raises(EstimationError, match="section 1: measured bend"):
        estimator.estimate([[0.1, 0.0], [3.0, 2.0]])
    with pytest.raises(EstimationError, match="section 0: measured bend is not finite"):
        estimator.estimate([[np.nan, 0.0], [0.0, 0.0]])
    with pytest.raises(EstimationError, match="shape"):
        estimator.estimate([0.1, 0.2, 0.3])
    ext = CurvatureEstimator(PccModel(OCTARM, extensible=True), "joint")
    with pytest.raises(EstimationError, match="section 2: measured arc length"):
        ext.estimate([[0, 0, 0.19], [0, 0, 0.19], [0, 0, 0.5]])
    with pytest.raises(ValueError, match="segments_per_section=2"):
        CurvatureEstimator(PccModel(OCTARM_CH3, 3), "sequential")
    with pytest.raises(ValueError, match="method"):
        CurvatureEstimator(HANGING, "fminsearch")


def test_estimator_system_from_bends_and_from_tendon_lengths(equilibria):
    q_true = equilibria[4]
    plant = PccPlant(HANGING)
    pc = plant.CreateDefaultContext()
    plant.set_configuration(pc, q_true)
    for kind, port in (("section_bends", "section_bends"), ("tendon_lengths", "tendon_lengths")):
        estimator = MinimumEnergyEstimator(HANGING, "joint", input=kind)
        context = estimator.CreateDefaultContext()
        estimator.GetInputPort(kind).FixValue(context, plant.GetOutputPort(port).Eval(pc))
        q = estimator.GetOutputPort("q_estimate").Eval(context)
        assert np.abs(q - q_true).max() < 1e-4
        assert estimator.GetOutputPort("converged").Eval(context)[0] == 1.0
    context = estimator.CreateDefaultContext()
    estimator.GetInputPort("tendon_lengths").FixValue(context, np.full(6, np.nan))
    with pytest.raises(EstimationError, match="'tendon_lengths'"):
        estimator.GetOutputPort("q_estimate").Eval(context)


def test_estimator_in_a_diagram_and_warm_start():
    builder = DiagramBuilder()
    plant = builder.AddSystem(PccPlant(HANGING))
    estimator = builder.AddSystem(MinimumEnergyEstimator(HANGING, "joint"))
    builder.Connect(plant.GetOutputPort("section_bends"), estimator.GetInputPort("section_bends"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    plant.GetInputPort("tau").FixValue(pc, np.zeros(8))
    q = np.array([0.1, 0.2, 0.15, 0.25, -0.3, 0.4, -0.35, 0.45])
    plant.set_configuration(pc, q)
    ec = estimator.GetMyContextFromRoot(context)
    first = estimator.GetOutputPort("q_estimate").Eval(ec)
    np.testing.assert_allclose(HANGING.section_bends(first), HANGING.section_bends(q), atol=1e-14)
    cold = estimator.estimator.estimate(HANGING.section_bends(q))[1]["iterations"]
    warm = estimator.estimator.estimate(HANGING.section_bends(q), warm_start=first)[1]["iterations"]
    assert warm < cold and warm == 0


def test_sequential_split_at_the_midpoint_placement_matches_the_joint_estimate_and_brute_force():
    """Planar bends: eq. 3.57's split is exact, for joints at the segments' midpoints too."""
    model = PccModel(OCTARM_CH3, joint_placement="midpoint")
    bends = np.array([[0.0, 0.5], [0.0, 0.9]])
    sequential = estimate_curvature_distribution(model, bends, "sequential")
    joint = estimate_curvature_distribution(model, bends, "joint")
    assert np.abs(sequential - joint).max() < 1e-6
    single = PccModel(OCTARM_CH3[1:], joint_placement="midpoint")
    q = estimate_curvature_distribution(single, [[0.0, 1.1]], "sequential")

    def energy(a):  # the model's own potential along the split (no estimator code)
        return single.potential_energy(np.array([0.0, a, 0.0, 1.1 - a]))

    best = scipy.optimize.minimize_scalar(
        energy, bounds=(-1, 2), method="bounded", options={"xatol": 1e-12}
    )
    assert q[1] == pytest.approx(best.x, abs=1e-7)


def test_a_bad_warm_start_is_refused_by_name_not_a_process_abort():
    """Drake's SetPositions aborts the process on non-finite positions: the estimator checks its
    warm start first (run in a child process, so an abort would show as its exit code)."""
    import subprocess
    import sys

    script = """
import numpy as np
from continuum_drake.estimator import CurvatureEstimator
from continuum_drake.params import OCTARM_CH3
from continuum_drake.pcc import PccModel
estimator = CurvatureEstimator(PccModel(OCTARM_CH3))
for warm in (np.full(8, np.nan), np.full(8, np.inf), [0.0] * 3):
    try:
        estimator.estimate([0.1, 0.2, 0.1, 0.0], warm_start=warm)
    except ValueError as error:
        print("refused:", error)
"""
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr[-1000:]
    assert result.stdout.count("refused: warm_start") == 3
