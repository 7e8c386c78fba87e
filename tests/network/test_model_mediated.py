"""Model-mediated teleoperation: the slave's environment estimator, the master's renderer, and the
loop in experiment 3 over a 2 s link."""

import math

import numpy as np
import pytest

from continuum_drake.kinematics import tendon_jacobian
from continuum_drake.network import (
    EnvironmentEstimator,
    EstimatorParams,
    ModelRenderer,
    RendererParams,
)
from continuum_drake.network.model_mediated import MODEL_FIELDS, passive_bound_gain
from continuum_drake.params import HAPTIC_RATE, HAPTOCT, OCTARM
from continuum_drake.pcc import PccModel

MODEL = PccModel(OCTARM, 2, extensible=True, gravity=(0, 0, 0))
DISTAL_V = MODEL.v_index[4:6]
DISTAL_U = MODEL.u_index[4:6]


def step(system, context):
    """Advance a system with one periodic discrete update to its next tick."""
    values = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(values)
    context.SetTime(
        context.get_time() + system.GetUniquePeriodicDiscreteUpdateAttribute().period_sec()
    )


def wall_forces(U, V, normal, offset, stiffness, noise=0.0, rng=None):
    """Generalized contact forces of a half-plane n . (U, V) <= c of stiffness K [N m/rad] on the
    distal section: the moment -K p n on each of its joints (their mean, as the estimator reads)."""
    tau = np.zeros(MODEL.nq)
    penetration = normal @ [U, V] - offset
    if penetration > 0:
        tau[DISTAL_U], tau[DISTAL_V] = -stiffness * penetration * normal
    if noise:
        tau += rng.normal(0, noise, MODEL.nq)
    return tau


def command(U, V):
    c = np.array([v for s in OCTARM for v in (0.0, 0.0, s.length)])
    c[6], c[7] = U, V
    return c


def test_estimator_finds_the_wall_its_stiffness_and_forgets_it_when_it_goes():
    estimator = EnvironmentEstimator(MODEL)
    context = estimator.CreateDefaultContext()
    rng = np.random.default_rng(0)
    normal = np.array([np.sin(0.3), np.cos(0.3)])  # a wall 0.3 rad off the v axis
    offset, stiffness = 0.1, 5.0
    model = estimator.GetOutputPort("model")
    assert model.Eval(context)[0] == 0  # "no contact model"
    for k in range(1000):  # 4 s: in and out of the wall, noisy moments
        depth = 0.2 * math.sin(2 * math.pi * k / 250) + 0.05
        U, V = normal * depth
        estimator.GetInputPort("command").FixValue(context, command(U, V))
        estimator.GetInputPort("contact_forces").FixValue(
            context, wall_forces(U, V, normal, offset, stiffness, 0.005, rng)
        )
        step(estimator, context)
    m = dict(zip(MODEL_FIELDS, model.Eval(context)))
    assert m["valid"] == 1
    assert np.degrees(np.arccos(np.clip([m["normal_u"], m["normal_v"]] @ normal, -1, 1))) < 3
    assert m["offset"] == pytest.approx(offset, abs=0.01) and m["offset_sigma"] < 0.02
    assert (
        m["stiffness"] == pytest.approx(stiffness, rel=0.2)
        and m["stiffness_sigma"] < m["stiffness"]
    )
    # The wall is gone: commanded well beyond it with no force, the model lapses after stale_time.
    U, V = normal * 0.3
    estimator.GetInputPort("command").FixValue(context, command(U, V))
    estimator.GetInputPort("contact_forces").FixValue(context, np.zeros(MODEL.nq))
    ticks = int(EstimatorParams().stale_time / EstimatorParams().period) + 3
    for _ in range(ticks):
        step(estimator, context)
    assert model.Eval(context)[0] == 0


def test_estimator_follows_an_obstacle_that_comes_nearer():
    estimator = EnvironmentEstimator(MODEL)
    context = estimator.CreateDefaultContext()
    normal = np.array([0.0, 1.0])
    model = estimator.GetOutputPort("model")

    def sweep(path, offset):
        for V in path:
            estimator.GetInputPort("command").FixValue(context, command(0.0, V))
            estimator.GetInputPort("contact_forces").FixValue(
                context, wall_forces(0.0, V, normal, offset, 5.0)
            )
            step(estimator, context)

    approach = np.concatenate([np.linspace(-0.1, 0.3, 60), np.linspace(0.3, -0.1, 60)])
    for _ in range(3):
        sweep(approach, 0.2)
    assert model.Eval(context)[0] == 1 and model.Eval(context)[3] == pytest.approx(0.2, abs=0.01)
    # In contact, the wall steps nearer and the master backs off but stays in contact: the
    # boundary follows the contact at once.
    sweep(np.linspace(-0.1, 0.3, 60), 0.2)
    sweep(np.linspace(0.3, 0.15, 40), 0.1)
    assert model.Eval(context)[3] == pytest.approx(0.15, abs=1e-9)
    # New approaches find the new wall (earlier onsets fade by episode_forgetting each).
    for _ in range(3):
        sweep(approach, 0.1)
    assert model.Eval(context)[3] == pytest.approx(0.1, abs=0.02)


def _renderer_context(renderer, V, model, slave_error=(0.0, 0.0)):
    context = renderer.CreateDefaultContext()
    renderer.GetInputPort("model").FixValue(context, model)
    q = np.tile([0.0, 0.0, HAPTOCT.rest_length], HAPTOCT.num_sections)
    q[7] = V
    J = tendon_jacobian(HAPTOCT.cable_offset)
    renderer.GetInputPort("cable_lengths").FixValue(
        context, np.concatenate([J @ q[3 * i : 3 * i + 3] for i in range(3)])
    )
    renderer.GetInputPort("slave_error").FixValue(context, np.asarray(slave_error, dtype=float))
    return context


def test_renderer_is_a_passive_bound_that_fades_in_with_bounded_force_steps():
    params = RendererParams()
    renderer = ModelRenderer(params)
    model = np.array(
        [1.0, 0.0, 1.0, 0.0, 5.0, 0.01, 0.5]
    )  # wall at V = 0 (rendered at contact_depth)
    assert renderer.gain == pytest.approx(0.5 * passive_bound_gain())
    inside = _renderer_context(renderer, params.contact_depth + 0.02, model)
    forces = [renderer.GetOutputPort("cable_forces").Eval(inside).copy()]
    for _ in range(int(0.5 * HAPTIC_RATE)):
        step(renderer, inside)
        forces.append(renderer.GetOutputPort("cable_forces").Eval(inside).copy())
    forces = np.array(forces)
    distal = forces[-1, 6:9]
    J = tendon_jacobian(HAPTOCT.cable_offset)
    assert np.all(distal[J[:, 1] > 0] > 1.0) and np.all(
        distal[J[:, 1] <= 0] == 0
    )  # the lengthening cables pull
    law = np.minimum(
        params.force_limit, renderer.gain * 0.02 * np.maximum(J[:, 1], 0) / HAPTOCT.cable_offset
    )
    np.testing.assert_allclose(distal, law, rtol=1e-9)  # experiment 2's bound law, 0.02 rad in
    per_ms = int(math.ceil(1e-3 * HAPTIC_RATE))
    window_change = np.abs(forces[per_ms:] - forces[:-per_ms]).max()
    assert window_change <= params.force_step * params.force_limit + 1e-12
    assert renderer.GetOutputPort("rendered_model").Eval(inside)[0] == 1.0
    outside = _renderer_context(renderer, params.contact_depth - 0.01, model)
    for _ in range(int(0.5 * HAPTIC_RATE)):
        step(renderer, outside)
    np.testing.assert_allclose(renderer.GetOutputPort("cable_forces").Eval(outside), 0.0)
    # The model vanishes: the wall fades out over blend_time.
    renderer.GetInputPort("model").FixValue(inside, np.concatenate([[0.0], model[1:]]))
    for _ in range(int(params.blend_time * HAPTIC_RATE) + 2):
        step(renderer, inside)
    assert renderer.GetOutputPort("rendered_model").Eval(inside)[0] == 0.0


def test_renderer_drift_correction_moves_the_wall_towards_a_blocked_slave():
    # The slave reports its own command-minus-reached error: transport delay is not drift.
    params = RendererParams(
        passivity_fraction=0.01
    )  # a soft wall that holds the master unsaturated
    renderer = ModelRenderer(params)
    model = np.array([1.0, 0.0, 1.0, 0.2, 5.0, 0.01, 0.5])
    wall = 0.2 + params.contact_depth
    lag = 0.08  # the slave stopped 0.08 rad short of its command along the normal
    context = _renderer_context(renderer, wall + 0.001, model, slave_error=(0.0, lag))
    for _ in range(int(1.0 * HAPTIC_RATE)):
        step(renderer, context)
    rendered = renderer.GetOutputPort("rendered_model").Eval(context)[3]
    assert rendered == pytest.approx(
        wall - min(params.drift_limit, lag - params.drift_tolerance), abs=1e-6
    )
    consistent = _renderer_context(renderer, wall + 0.001, model, slave_error=(0.0, 0.01))
    for _ in range(int(1.0 * HAPTIC_RATE)):
        step(renderer, consistent)
    assert renderer.GetOutputPort("rendered_model").Eval(consistent)[3] == pytest.approx(wall)


def test_bad_inputs_and_parameters_are_named():
    renderer = ModelRenderer()
    context = _renderer_context(renderer, 0.0, np.array([1.0, 0.0, 1.0, 0.0, 5.0, 0.01, 0.5]))
    renderer.GetInputPort("model").FixValue(context, np.full(7, np.nan))
    with pytest.raises(ValueError, match="'model'"):
        step(renderer, context)
    estimator = EnvironmentEstimator(MODEL)
    econtext = estimator.CreateDefaultContext()
    estimator.GetInputPort("command").FixValue(econtext, command(0.0, 0.0))
    estimator.GetInputPort("contact_forces").FixValue(econtext, np.full(MODEL.nq, np.inf))
    with pytest.raises(ValueError, match="contact_forces"):
        step(estimator, econtext)
    for call, name in (
        (lambda: EstimatorParams(forgetting=0), "forgetting"),
        (lambda: EstimatorParams(section=-1), "section"),
        (lambda: EnvironmentEstimator(MODEL, EstimatorParams(section=3)), "section"),
        (lambda: RendererParams(force_step=2), "force_step"),
        (lambda: RendererParams(passivity_fraction=0), "passivity_fraction"),
    ):
        with pytest.raises(ValueError, match=name):
            call()


def test_renderer_gain_follows_the_device_damping():
    from continuum_drake.haptoct import DeviceDynamics

    damped = DeviceDynamics(axial_damping=100.0)
    assert ModelRenderer(dynamics=damped).gain == pytest.approx(2 * ModelRenderer().gain)


def test_both_systems_convert_to_autodiff():
    for system in (EnvironmentEstimator(MODEL), ModelRenderer()):
        converted = system.ToAutoDiffXd()
        assert converted.num_input_ports() == system.num_input_ports()


@pytest.mark.slow
def test_model_mediated_experiment_3_over_a_2_s_link_feels_the_wall_where_it_is():
    from continuum_drake.experiments.channels import channel_metrics
    from continuum_drake.experiments.teleoperation import experiment_config, run_config

    result = run_config(
        experiment_config(
            "unknown_obstacle", 2.0, duration=20.0, channel="model_mediated", log_period=0.002
        )
    )
    metrics = channel_metrics(result)
    assert metrics["obstacle_direction_error_deg"] <= 10
    assert metrics["felt_contact_force_N"] >= 2
    assert metrics["contact_force_fraction"] >= 0.7 and metrics["stable"]
    assert metrics["felt_contact_stiffness_N_per_m"] > 1000
    model = result.signals["environment_model"]
    assert (
        model[:, 0].max() == 1 and abs(model[-1, 3]) < 0.15
    )  # the plane through the straight backbone
