"""2.4's scenario: a distal contact bends the proximal section. The direct channel lets the
operator feel it a round trip late, the model-mediated one not at all, the proximal model ahead
of the slave."""

import numpy as np
import pytest

from continuum_drake.experiments.proximal_contact import (
    ProximalContactStudy,
    onset_lag,
    proximal_contact_config,
    run_proximal_contact,
)


@pytest.fixture(scope="module")
def runs():
    study = ProximalContactStudy.quick_study()
    return {case: run_proximal_contact(case, study) for case in study.cases}


def test_the_distal_contact_bends_the_proximal_section(runs):
    for case, run in runs.items():
        assert run["contact_force"].max() > 0.5, case
        assert run["max_proximal_deflection_rad"] > 0.02, case


def test_what_the_operator_feels_on_the_proximal_section(runs):
    direct, mmt, proximal = runs["direct"], runs["model_mediated"], runs["proximal_model"]
    assert mmt["max_felt_proximal_N"] < 1e-9  # the half-plane model shows no proximal force
    assert mmt["max_felt_distal_N"] > 1.0  # ... but it renders the distal wall
    assert direct["max_felt_proximal_N"] > 0.05
    assert proximal["max_felt_proximal_N"] > 0.05
    # Direct: felt after the slave deflects (the delay); the model: before it.
    assert direct["felt_proximal_lag_s"] > 0.05
    assert proximal["felt_proximal_lag_s"] < 0.0


def test_the_box_touches_the_distal_section_only():
    config = proximal_contact_config("direct", ProximalContactStudy())
    (box,) = config.body_contact.obstacles
    assert box.position[2] - box.size[2] / 2 > 0.42  # clear of the middle section's end
    with pytest.raises(ValueError, match="case"):
        proximal_contact_config("wave", ProximalContactStudy())


def test_onset_lag_finds_a_shift():
    t = np.arange(0.0, 5.0, 0.01)
    cause = np.clip(t - 1.0, 0.0, 1.0)
    assert onset_lag(t, cause, np.clip(t - 1.3, 0.0, 1.0)) == pytest.approx(0.3, abs=0.011)
    assert onset_lag(t, cause, np.zeros_like(t)) is None
