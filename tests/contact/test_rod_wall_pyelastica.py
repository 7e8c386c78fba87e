"""PyElastica's Cosserat rod against a plane (its RodPlaneContact, an independent engine and
contact model) and the PCC model with BodyContact, for one load case: the soft rod bent by an
end moment onto a frictionless wall."""

import pytest

from continuum_drake.experiments.contact import rod_against_wall_vs_pyelastica


def test_the_rod_on_a_wall_matches_pyelastica():
    coarse, fine = (rod_against_wall_vs_pyelastica(elements=n) for n in (20, 40))
    for run, elements in ((coarse, 20), (fine, 40)):
        assert run["speed_pyelastica"] < 0.05  # at rest
        assert run["residual"] < 1e-6
        # Both lean on the wall with their tips only: our tip's rounded end, PyElastica's last
        # element's centre (half an element from its tip, so its tip overshoots a little).
        assert run["contacts_drake"] == ["seg9"]
        assert run["contact_elements_pyelastica"] == [elements - 1]
        assert run["tip_pyelastica"][0] > run["tip_drake"][0]
    # The difference is that overshoot: it halves with the element's length.
    assert fine["deflection_error"] < 0.04
    assert coarse["deflection_error"] / fine["deflection_error"] == pytest.approx(2.0, rel=0.2)
