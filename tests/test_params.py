"""Parameter dataclasses and presets."""

import dataclasses
import math

import pytest

from continuum_drake.params import (
    HAPTOCT,
    OCTARM,
    OCTARM_CH3,
    TENDRIL,
    HaptOctParams,
    SectionParams,
    TendrilParams,
)


def test_table_3_1_values():
    proximal, distal = OCTARM_CH3
    assert (proximal.mass, proximal.length, proximal.radius) == (0.60, 0.19, 0.045)
    assert (proximal.k_u, proximal.k_v, proximal.b_u, proximal.b_v) == (2.4, 2.4, 0.6, 0.6)
    assert (distal.mass, distal.length, distal.radius) == (0.25, 0.19, 0.03)
    assert (distal.k_u, distal.k_v, distal.b_u, distal.b_v) == (1.13, 1.13, 0.15, 0.15)
    assert not proximal.extensible and not distal.extensible


def test_octarm_sections_extend_about_30_percent_around_mid_length():
    assert len(OCTARM) == 3
    for section in OCTARM:
        assert section.extensible
        assert section.s_max / section.s_min == pytest.approx(1.30)
        assert 0.5 * (section.s_min + section.s_max) == pytest.approx(section.length)
        assert section.k_s > 0 and section.b_s > 0
    # Middle and tip bend like Table 3.1's proximal and distal sections.
    assert OCTARM[1].k_u == OCTARM_CH3[0].k_u and OCTARM[2].mass == OCTARM_CH3[1].mass


def test_haptoct_encoder_resolution_is_39_9_um():
    assert HAPTOCT.encoder_resolution == pytest.approx(39.9e-6, abs=0.05e-6)
    assert HAPTOCT.max_length == pytest.approx(0.20)
    assert HAPTOCT.num_sections == 3


def test_tendril_segments_reach_the_search_bends():
    for i, (n, bend) in enumerate(zip(TENDRIL.segments_per_section, (90, 180))):
        assert n * TENDRIL.joint_limit >= math.radians(bend) - 1e-9
        assert n * TENDRIL.element_length(i) == pytest.approx(TENDRIL.section_lengths[i])
        assert TENDRIL.rod_length(i) > 0


def test_presets_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        OCTARM[0].mass = 2.0


GOOD = dict(mass=1.0, length=0.2, radius=0.03, k_u=1.0, k_v=1.0, b_u=0.1, b_v=0.1, d=0.02)


@pytest.mark.parametrize(
    "change, name",
    [
        ({"mass": 0.0}, "mass"),
        ({"length": -0.2}, "length"),
        ({"radius": float("nan")}, "radius"),
        ({"d": 0.0}, "d"),
        ({"k_u": -1.0}, "k_u"),
        ({"b_v": float("inf")}, "b_v"),
        ({"s_min": 0.1}, "s_min and s_max"),
        ({"s_min": 0.25, "s_max": 0.3}, "s_min"),
        ({"s_min": 0.1, "s_max": 0.15}, "s_max"),
        ({"s_min": 0.1, "s_max": 0.3, "k_s": -5.0}, "k_s"),
    ],
)
def test_section_params_validation_names_the_field(change, name):
    with pytest.raises(ValueError, match=name):
        SectionParams(**{**GOOD, **change})


def test_device_params_validation():
    with pytest.raises(ValueError, match="rest_length"):
        HaptOctParams(rest_length=0.0)
    with pytest.raises(ValueError, match="num_sections"):
        HaptOctParams(num_sections=0)
    with pytest.raises(ValueError, match="segments_per_section"):
        TendrilParams(segments_per_section=(5, 0))
    with pytest.raises(ValueError, match="one entry per section"):
        TendrilParams(segments_per_section=(5,))
    with pytest.raises(ValueError, match=r"section_lengths\[1\]"):
        TendrilParams(section_lengths=(0.5, 0.02))
