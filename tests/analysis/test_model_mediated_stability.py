"""The model-mediated loop at a contact as a periodic linear system: its links deliver after
the delay, without drift correction only the local loop remains, and at long delays the
critical drift gain is the closed form (k_wall + K_hand) / (kappa k_wall)."""

from dataclasses import replace

import numpy as np
import pytest

from continuum_drake.analysis.model_mediated import (
    ContactPoint,
    critical_drift_gain,
    linearize_model_mediated,
)
from continuum_drake.experiments.teleoperation import experiment_config
from continuum_drake.kinematics import tendon_jacobian
from continuum_drake.network import LinkParams
from continuum_drake.network.model_mediated import ModelRenderer
from continuum_drake.params import HAPTOCT

H = 1 / 2500


def config(delay, rate=2500 / 96):
    delay = round(delay / H) * H
    base = experiment_config("unknown_obstacle", delay, channel="model_mediated")
    return replace(
        base,
        master_to_slave=LinkParams(rate=rate, delay=delay, seed=0),
        slave_to_master=LinkParams(rate=rate, delay=delay, seed=1),
    )


def test_without_drift_correction_only_the_local_loop_is_left_and_it_is_stable():
    radii = [
        linearize_model_mediated(config(delay), drift_gain=0.0).spectral_radius()
        for delay in (0.1, 0.5, 2.0)
    ]
    assert max(radii) < 1.0 and np.ptp(radii) < 1e-9


def test_a_master_motion_reaches_the_slave_after_the_delay():
    linear = linearize_model_mediated(config(0.1))
    d = int(round(0.1 / H))
    x = np.zeros(linear.size)
    x[linear.blocks["dev_q"].start + 7] = 1.0  # the distal section's v, along the normal (0, 1)
    held = linear.blocks["fwd_held"].start
    assert (linear.transition(d) @ x)[held] == 0.0
    assert (linear.transition(d + 1) @ x)[held] == pytest.approx(
        1.0
    )  # sent at tick 0, delivered at tick d


@pytest.mark.parametrize("kappa", [1.0, 0.5])
def test_the_long_delay_critical_gain_is_the_closed_form(kappa):
    c = config(2.0)
    renderer = ModelRenderer(c.channel.model_renderer, rate=c.haptic_rate, dynamics=c.device)
    J = tendon_jacobian(HAPTOCT.cable_offset)
    k_wall = renderer.gain * np.sum(np.maximum(J[:, 1], 0.0) ** 2) / HAPTOCT.cable_offset
    closed_form = (k_wall + c.operator.bend_stiffness) / (kappa * k_wall)
    assert critical_drift_gain(c, ContactPoint(kappa=kappa)) == pytest.approx(closed_form, rel=0.01)


def test_the_slave_reports_its_shortfall_through_a_first_order_lag():
    # A unit command held at the slave: the report starts at 1 (nothing reached yet) and decays to
    # kappa with the time constant tau, exactly over each tick.
    kappa, tau = 0.25, 0.05
    linear = linearize_model_mediated(
        config(0.1), ContactPoint(kappa=kappa, slave_time_constant=tau), drift_gain=0.0
    )
    x = np.zeros(linear.size)
    held, r = linear.blocks["fwd_held"].start, linear.blocks["slave_r"].start
    x[held] = 1.0
    d, L = int(round(0.1 / H)), linear.period
    first = d % L + 1  # the tick after a packet arrived: held stays for L ticks
    for k in range(first, first + L - 1):
        x = linear.step(x, k)
    fade = np.exp(-H / tau)
    assert x[r] == pytest.approx((1 - kappa) * (1 - fade ** (L - 1)), rel=1e-9)
    # The back link sent at tick L (inside the loop) what the slave reported then: command - r.
    sent = linear.blocks["back_packets"].start
    assert x[sent] == pytest.approx(1 - (1 - kappa) * (1 - fade ** (L - first + 1)), rel=1e-9)
    assert x[sent] > kappa  # short of its command by more than at rest


def test_a_slow_slave_lowers_the_critical_gain():
    c = config(0.5)
    quick, slow = (
        critical_drift_gain(c, ContactPoint(kappa=0.25, slave_time_constant=tau), high=100.0)
        for tau in (0.0, 0.05)
    )
    assert slow < 0.8 * quick


def test_the_default_drift_gain_is_stable_at_every_delay():
    for delay in (0.1, 0.5, 2.0):
        assert linearize_model_mediated(config(delay)).spectral_radius() < 1.0


def test_bad_settings_are_named():
    c = config(0.5)
    with pytest.raises(ValueError, match="same delay and rate"):
        linearize_model_mediated(
            replace(c, slave_to_master=LinkParams(rate=2500 / 96, delay=0.2, seed=1))
        )
    with pytest.raises(ValueError, match="kappa"):
        ContactPoint(kappa=1.5)
    with pytest.raises(ValueError, match="normal"):
        ContactPoint(normal=(1.0, 1.0))
    with pytest.raises(ValueError, match="slave_time_constant"):
        ContactPoint(slave_time_constant=-0.1)


@pytest.mark.slow
def test_the_stability_script_writes_its_figure_and_summary(tmp_path):
    import json
    import os
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    result = subprocess.run(
        [
            sys.executable,
            os.path.join(root, "diagrams", "mmt_stability.py"),
            "--quick",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "critical_drift_gain.png").stat().st_size > 10000
    for delay in ("0.1", "0.5", "2"):
        assert min(summary["critical_drift_gain"][delay]) > summary["default_drift_gain"]
        assert summary["spectral_radius_at_default_26Hz"][delay] < 1.0
    assert summary["critical_drift_gain"]["2"][0] == pytest.approx(
        summary["long_delay_limit"], rel=0.01
    )  # 26 Hz
    # The nonlinear check at 0.5 s: the slave gives way (kappa about 0.23, tau about 55 ms, both
    # measured), and a small perturbation of the settled press decays at half the critical gain
    # and grows at twice it, at rates near the linear model's.
    check = summary["nonlinear_check"]
    assert (tmp_path / "nonlinear_check.png").stat().st_size > 10000
    point = check["delays"]["0.5"]
    assert 0.1 < point["kappa"] < 0.4 and 0.02 < point["slave_time_constant_s"] < 0.2
    half, twice = point["runs"]
    assert (
        max(half["max_cable_force_N"], twice["max_cable_force_N"]) < 100.0
    )  # the lifted 1000 N limit is far
    assert (
        half["stable_linear"]
        and half["stable_nonlinear"]
        and half["envelope_rate_nonlinear"] < -0.3
    )
    assert (
        not twice["stable_linear"]
        and not twice["stable_nonlinear"]
        and twice["envelope_rate_nonlinear"] > 0.2
    )
    assert check["verdicts_agree"]
