"""Linearisation of the sampled-data teleoperation loop against the nonlinear diagram."""

from dataclasses import replace

import numpy as np
import pytest

from continuum_drake.analysis import (
    SEEDED_BLOCKS,
    SHARED_BLOCKS,
    analysis_config,
    critical_value,
    delay_stability_map,
    diagram_jacobian,
    jacobian_mismatch,
    linear_jacobian,
    linear_response,
    linearize_teleoperation,
    simulate_perturbation,
    validate_point,
)
from continuum_drake.haptoct import ImpedanceParams
from continuum_drake.network import LinkParams
from continuum_drake.slave import SurfaceParams
from continuum_drake.teleop import WaveChannelConfig


def test_linear_model_tracks_the_nonlinear_diagram_step_by_step():
    config = analysis_config(0.05, C_e=300.0, duration=1.0)
    linear = linearize_teleoperation(config)
    perturbation = np.tile([0.01, -0.01, 0.001], 3)
    t, nonlinear = simulate_perturbation(config, perturbation, 1.0)
    _, predicted = linear_response(linear, perturbation, 1.0)
    predicted = predicted[: len(t)]
    above = nonlinear > 2e-4  # above the encoder-quantisation floor
    assert above.sum() > 30
    np.testing.assert_allclose(nonlinear[above], predicted[above], rtol=0.05)


def test_assembled_model_is_the_autodiff_jacobian_of_the_whole_diagram():
    # 0.1 s each way, two hyperperiods (0.384 s): every packet path, the round trip and all
    # four rates (2.5 kHz, 500 Hz, 250 Hz, 26 Hz) are inside the product.
    config = analysis_config(0.1, C_e=467.0)
    ticks = 960
    J, rows, columns = diagram_jacobian(config, ticks)
    assert list(rows) == list(SHARED_BLOCKS) and list(columns) == list(SEEDED_BLOCKS)
    L = linear_jacobian(linearize_teleoperation(config), ticks)
    assert (
        J.shape == L.shape == (124, 106)
    )  # the slave controller's state includes its re-engage flag and stale time
    mismatch = jacobian_mismatch(J, L, rows, columns)
    assert max(mismatch.values()) < 1e-10
    # The loop is closed in the Jacobian: the slave reaches the master and back.
    assert np.linalg.norm(J[rows["dev_q"], columns["plant"]]) > 1e-3
    assert np.linalg.norm(J[rows["plant"], columns["dev_q"]]) > 1e-3
    # The check can fail: the linear model of a link one period slower does not match.
    slower = analysis_config(0.1 + 96 / 2500, C_e=467.0)
    wrong = jacobian_mismatch(
        J, linear_jacobian(linearize_teleoperation(slower), ticks), rows, columns
    )
    assert max(wrong.values()) > 0.1


def test_diagram_jacobian_rejects_bad_arguments():
    with pytest.raises(ValueError, match="ticks"):
        diagram_jacobian(analysis_config(0.1), 0)
    with pytest.raises(ValueError, match="at least one link period"):
        diagram_jacobian(analysis_config(0.02), 10)
    base = analysis_config(0.1)
    for gains in (
        replace(base.slave_controller, law="mpc"),
        replace(base.slave_controller, feedforward="adaptive"),
    ):
        with pytest.raises(ValueError, match="slave_controller"):
            diagram_jacobian(replace(base, slave_controller=gains), 96)
    with pytest.raises(ValueError, match="slave_gravity"):
        diagram_jacobian(replace(base, slave_gravity=[0.0, 0.0, 9.81]), 96)


def test_monodromy_is_the_product_of_the_steps():
    linear = linearize_teleoperation(analysis_config(0.0, C_e=500.0))
    x = np.random.default_rng(0).standard_normal(linear.size)
    y = x.copy()
    for k in range(linear.period):
        y = linear.step(y, k)
    np.testing.assert_allclose(linear.monodromy() @ x, y, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "C_e, amplitude, window", [(300.0, 0.02, (1.0, 3.0)), (800.0, 0.0005, (0.5, 2.5))]
)
def test_growth_rate_and_verdict_agree_with_simulation(C_e, amplitude, window):
    config = analysis_config(0.1, C_e=C_e, duration=window[1] + 0.5)
    result = validate_point(config, np.tile([amplitude, amplitude, amplitude / 10], 3), *window)
    assert result["stable_linear"] == result["stable_nonlinear"]
    assert result["envelope_rate_nonlinear"] == pytest.approx(result["sigma_linear"], rel=0.2)


def test_stability_map_and_critical_value():
    gains = [200.0, 400.0, 800.0, 1600.0]
    rho, sigma = delay_stability_map(lambda d, g: analysis_config(d, C_e=g), [0.0, 0.1], gains)
    assert rho.shape == (2, 4) and np.all(rho > 0)
    assert np.all(np.diff(rho[1]) > 0)  # at 0.1 s, more gain is less stable
    assert rho[1, 0] < 1 < rho[1, -1]
    np.testing.assert_allclose(sigma, np.log(rho) / 0.192)
    critical = critical_value(gains, rho[1])
    assert 400.0 < critical < 800.0
    assert critical_value([1, 2, 3], [0.5, 0.6, 0.7]) is None


def test_rejects_configurations_outside_the_linear_analysis():
    config = analysis_config(0.1)
    with pytest.raises(ValueError, match="surface"):
        linearize_teleoperation(replace(config, surface=SurfaceParams()))
    with pytest.raises(ValueError, match="deadband"):
        linearize_teleoperation(replace(config, impedance=ImpedanceParams(error_deadband=1e-4)))
    with pytest.raises(ValueError, match="constant delay: config.slave_to_master"):
        linearize_teleoperation(
            replace(config, slave_to_master=LinkParams(rate=2500 / 96, delay=0.1, jitter=0.01))
        )
    with pytest.raises(ValueError, match="direct channel"):
        linearize_teleoperation(replace(config, channel=WaveChannelConfig()))
    with pytest.raises(ValueError, match="in tension"):
        linearize_teleoperation(
            replace(config, impedance=replace(config.impedance, pretension=0.0))
        )
    with pytest.raises(ValueError, match="whole number of haptic periods"):
        linearize_teleoperation(
            replace(
                config,
                master_to_slave=LinkParams(rate=26.0, delay=0.1),
                slave_to_master=LinkParams(rate=26.0, delay=0.1),
            )
        )
