"""diagrams/estimated_teleoperation.py: a quick run writes its summary, figures and provenance;
the run with ``sensing: estimated`` stays on the arm, finds the contact from pressures,
encoders and IMUs alone, and its loop behaves as the ground-truth one does."""

import json

import pytest
from scripts import load_script

pytestmark = pytest.mark.slow


def test_quick_run_compares_estimated_sensing_with_ground_truth(tmp_path):
    main = load_script("estimated_teleoperation").main
    out = tmp_path / "estimated_teleoperation"
    main(["--quick", "--out", str(out)])
    for figure in ("comparison.png", "contact_estimate.png"):
        assert (out / figure).stat().st_size > 10_000
    assert json.loads((out / "run.json").read_text())["quick"] is True
    rows = {r["sensing"]: r for r in json.loads((out / "summary.json").read_text())}
    truth, estimated = rows["ground_truth"], rows["estimated"]
    assert truth["stable"] and estimated["stable"]
    assert estimated["rms_q_estimate_error"] < 0.01  # [rad, m]
    assert estimated["contact_estimate_error"] < 0.2  # of the true moment's peak
    # The slave touched the plane either way, and the operator felt it.
    assert estimated["felt_contact_force_N"] > 0.3 * truth["felt_contact_force_N"] > 0
