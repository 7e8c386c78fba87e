"""The teleoperation diagram (Fig. 2.7) and experiments 1-3 of 2.2.9, with faults."""

import numpy as np
import pytest

from continuum_drake.experiments.teleoperation import DISTAL, experiment_config, run_teleoperation
from continuum_drake.haptoct import ImpedanceParams
from continuum_drake.network import LinkParams
from continuum_drake.teleop import MakeTeleoperation, TeleopConfig, simulate_teleoperation


def test_diagram_has_the_blocks_of_fig_2_7():
    diagram = MakeTeleoperation(experiment_config("unknown_obstacle"))
    names = {s.get_name() for s in diagram.GetSystems()}
    for name in (
        "operator",
        "haptoct_device",
        "impedance",
        "master_kinematics",
        "link_master_to_slave",
        "link_slave_to_master",
        "error_to_master",
        "slave_controller",
        "pressure_saturation",
        "muscles",
        "octarm",
        "surface",
    ):
        assert name in names
    assert diagram.num_continuous_states() == 0  # discrete slave: no integrator restarts at 2.5 kHz
    assert "graph" in diagram.GetGraphvizString()


@pytest.mark.slow
def test_max_length_forces_exceed_3n_in_proportion_to_overextension():
    result = run_teleoperation("max_length")
    s = result.summary
    assert s["max_overextension_m"] > 0.0075
    assert min(s["final_distal_forces_N"]) > 3.0
    np.testing.assert_allclose(s["force_per_overextension_N_per_m"], 400.0, rtol=0.02)
    lengths = result.signals["master_cable_lengths"][-1, 3 * DISTAL : 3 * DISTAL + 3]
    forces = result.signals["cable_forces"][-1, 3 * DISTAL : 3 * DISTAL + 3]
    np.testing.assert_allclose(forces, 400.0 * (lengths - 0.13), atol=1e-9)  # each cable its own


@pytest.mark.slow
def test_known_obstacle_force_only_for_positive_u_and_never_on_cables_1_and_3():
    result = run_teleoperation("known_obstacle")
    s = result.summary
    assert s["cable1_max_N"] == 0.0 and s["cable3_max_N"] == 0.0
    assert s["force_while_u_nonpositive_N"] == 0.0
    assert s["max_cable_force_N"] > 2.0
    assert s["obstacle_direction_error_deg"] < 5.0


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.1])
def test_unknown_obstacle_is_felt_in_the_right_direction(delay):
    result = run_teleoperation("unknown_obstacle", one_way_delay=delay)
    s = result.summary
    assert s["finite"]
    assert s["obstacle_direction_error_deg"] <= 15.0
    assert s["contact_force_fraction"] >= 0.7
    assert s["max_contact_force_N"] > 1.0
    assert (
        0.0 <= s["min_cable_force_N"]
        and s["max_cable_force_N"] <= result.config.impedance.force_limit
    )


@pytest.mark.slow
def test_faults_loss_jitter_and_outages():
    outage_m2s, outage_s2m = (4.0, 5.0), (6.0, 7.0)
    config = experiment_config(
        "unknown_obstacle",
        duration=9.0,
        log_period=0.001,
        master_to_slave=LinkParams(loss=0.2, jitter=0.03, outages=(outage_m2s,), seed=11),
        slave_to_master=LinkParams(loss=0.2, jitter=0.03, outages=(outage_s2m,), seed=12),
    )
    result = simulate_teleoperation(config)
    s, t = result.signals, result.times
    assert all(np.all(np.isfinite(x)) for x in s.values())
    limit = config.impedance.force_limit
    assert s["cable_forces"].min() >= 0.0 and s["cable_forces"].max() <= limit
    # Master -> slave outage: after the watchdog timeout the slave holds the last command.
    stale = (t > outage_m2s[0] + 0.6) & (t < outage_m2s[1])
    assert np.all(s["watchdog"][stale, 0] == 1.0)
    assert np.ptp(s["slave_command"][stale], axis=0).max() == 0.0
    held = s["slave_section_bends"][stale]
    assert np.ptp(held, axis=0).max() < 0.02  # the slave stays put on the held command
    # ... and tracks again once packets flow.
    after = (t > outage_m2s[1] + 0.6) & (t < outage_s2m[0])
    assert np.all(s["watchdog"][after, 0] == 0.0)
    assert np.abs(s["slave_section_bends"][after] - s["slave_command"][after]).max() < 0.1
    # Slave -> master outage: when packets resume, the felt force changes by <= 10% of the
    # force limit per millisecond (1 ms samples).
    window = (t > outage_s2m[1] - 0.05) & (t < outage_s2m[1] + 0.5)
    per_ms = np.abs(np.diff(s["cable_forces"][window], axis=0)).max()
    assert per_ms <= 0.1 * limit + 1e-9


def test_invalid_configuration_is_rejected_with_names():
    with pytest.raises(ValueError, match="experiment"):
        experiment_config("pick_and_place")
    with pytest.raises(ValueError, match="one_way_delay"):
        experiment_config("max_length", one_way_delay=-0.1)
    with pytest.raises(ValueError, match="duration"):
        TeleopConfig(duration=0.0, intent=lambda t: (np.zeros(9), np.zeros(9)))
    with pytest.raises(ValueError, match="intent"):
        TeleopConfig(intent=42)
    with pytest.raises(ValueError, match="force_limit"):
        experiment_config("max_length", impedance=ImpedanceParams(force_limit=-1.0))
