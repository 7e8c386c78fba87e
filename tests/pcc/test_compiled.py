"""The compiled PCC dynamics (``pcc.compiled``, numba) against Drake's MultibodyPlant of the same
chain (``PccPlant(dynamics="multibody")``) within 1e-12, and the model's own Euler-Lagrange terms,
for base and midpoint joints, extensible or not, with and without gravity. (tests/test_mjcf.py
checks the default, compiled, plant against MuJoCo for 24 robots.) For AutoDiffXd the plant falls
back to MultibodyPlant and agrees."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator

from continuum_drake.params import SectionParams
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.pcc.compiled import CompiledPccDynamics

SECTION = SectionParams(
    mass=0.4, length=0.3, radius=0.02, k_u=2.0, k_v=3.0, b_u=0.3, b_v=0.2, d=0.01,
    s_min=0.2, s_max=0.4, k_s=200.0, b_s=5.0,
)  # fmt: skip

MODELS = {
    "base": dict(segments_per_section=2),
    "midpoint": dict(segments_per_section=3, joint_placement="midpoint"),
    "extensible": dict(segments_per_section=2, extensible=True),
    "extensible midpoint": dict(
        segments_per_section=2, extensible=True, joint_placement="midpoint"
    ),
    "no gravity": dict(segments_per_section=2, gravity=[0.0, 0.0, 0.0]),
}


def _model(name, sections=3):
    return PccModel([SECTION] * sections, **MODELS[name])


def _states(model, count=5, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = model.rest_q + rng.normal(0.0, 0.4, model.nq)
        if model.extensible:
            q[model.s_index] = model.rest_q[model.s_index] * rng.uniform(
                0.8, 1.2, len(model.s_index)
            )
        yield np.concatenate([q, rng.normal(0.0, 2.0, model.nq)]), rng.normal(0.0, 1.0, model.nq)


def _derivatives(plant, x, tau):
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, tau)
    context.SetContinuousState(x)
    return plant.EvalTimeDerivatives(context).CopyToVector()


@pytest.mark.parametrize("name", sorted(MODELS))
def test_the_compiled_derivative_matches_multibody_plant(name):
    model = _model(name)
    compiled, multibody = PccPlant(model), PccPlant(model, dynamics="multibody")
    for x, tau in _states(model):
        expected = _derivatives(multibody, x, tau)
        got = _derivatives(compiled, x, tau)
        scale = np.abs(expected).max()
        assert np.abs(got - expected).max() <= 1e-12 * scale, name


@pytest.mark.parametrize("name", ["base", "extensible midpoint"])
def test_mass_matrix_and_bias_match_the_models_own_algorithms(name):
    model = _model(name, sections=2)
    dynamics = CompiledPccDynamics(model)
    for x, _ in _states(model, 3, seed=1):
        q, qd = x[: model.nq], x[model.nq :]
        M, bias = dynamics.mass_and_bias(q, qd)
        expected_bias = model.coriolis_matrix(q, qd) @ qd + model.gravity_forces(q)  # eq. 3.26
        np.testing.assert_allclose(M, model.mass_matrix(q), rtol=0, atol=1e-13 * np.abs(M).max())
        np.testing.assert_allclose(bias, expected_bias, rtol=0, atol=1e-12 * np.abs(bias).max())


def test_autodiff_falls_back_to_multibody_plant_and_agrees():
    model = _model("base", sections=2)
    plant = PccPlant(model)
    ad = plant.ToAutoDiffXd()
    x, tau = next(_states(model))
    context = ad.CreateDefaultContext()
    ad.get_input_port(0).FixValue(context, [AutoDiffXd(t) for t in tau])
    context.SetContinuousState([AutoDiffXd(v) for v in x])
    got = np.array([d.value() for d in ad.EvalTimeDerivatives(context).CopyToVector()])
    np.testing.assert_allclose(got, _derivatives(plant, x, tau), rtol=1e-12, atol=1e-12)


def test_a_non_finite_state_is_named():
    model = _model("base", sections=2)
    plant = PccPlant(model)
    x, tau = next(_states(model))
    x[0] = np.nan
    with pytest.raises(ValueError, match="state"):
        _derivatives(plant, x, tau)


@pytest.mark.parametrize("name", ["base", "extensible midpoint"])
def test_the_compiled_discrete_update_matches_multibody_plant(name):
    """The discrete plant (the teleoperation slave's 2.5 kHz semi-implicit step, substeps
    included): 50 updates of the compiled plant against the MultibodyPlant one."""
    model = _model(name, sections=2)
    runs = []
    for dynamics in ("compiled", "multibody"):
        plant = PccPlant(model, dynamics, time_step=0.004)
        context = plant.CreateDefaultContext()
        x, tau = next(_states(model, seed=4))
        plant.get_input_port(0).FixValue(context, 20.0 * tau)  # fast: several substeps a step
        context.SetDiscreteState(x)
        Simulator(plant, context).AdvanceTo(0.2)  # 50 updates
        runs.append(context.get_discrete_state_vector().CopyToVector())
    assert np.abs(runs[1] - x).max() > 0.1  # it moved
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-10 * np.abs(runs[1]).max())


def test_a_diverging_discrete_step_is_named():
    model = _model("base", sections=2)
    plant = PccPlant(model, time_step=0.004)
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, np.full(model.nq, 1e9))
    with pytest.raises(ValueError, match="diverged"):
        Simulator(plant, context).AdvanceTo(0.1)


def test_accelerations_check_their_arguments():
    model = _model("base", sections=2)
    plant = PccPlant(model)
    zeros = np.zeros(model.nq)
    with pytest.raises(ValueError, match=r"q must have shape \(8,\)"):
        plant.accelerations(np.zeros(5), zeros, zeros)
    with pytest.raises(ValueError, match="qd must be finite"):
        plant.accelerations(zeros, np.full(model.nq, np.nan), zeros)
    with pytest.raises(ValueError, match=r"x must have shape \(16,\)"):
        CompiledPccDynamics(model).derivatives(np.zeros(3), zeros)
