"""diagrams/estimation.py: a quick run writes its summary, figure and provenance, and its
settings (EstimationStudy) round-trip through --print-config / --config."""

import json

import pytest
from scripts import load_script

from continuum_drake.config_io import load_config
from continuum_drake.experiments.estimation_tracking import EstimationStudy

pytestmark = pytest.mark.slow


def test_quick_run_writes_summary_and_figure(tmp_path, capsys):
    main = load_script("estimation").main
    with pytest.raises(SystemExit):
        main(["--print-config"])
    config = tmp_path / "study.yaml"
    config.write_text(capsys.readouterr().out)
    assert load_config(EstimationStudy, filename=str(config)) == EstimationStudy()
    out = tmp_path / "estimation"
    main(["--quick", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())["exp7"]
    for figure in ("tracking.png", "errors.png", "smoother.png"):
        assert (out / figure).stat().st_size > 10_000
    assert json.loads((out / "run.json").read_text())["quick"] is True
    assert set(summary) == {"plant_model", "stiffer_lighter", "softer_heavier"}
    right = summary["plant_model"]
    assert right["rms_orientation_error_rad"] < 1e-2
    assert len(right["normalised_q_error"]) == 8
    assert 0.0 <= right["nees_within_95"] <= 1.0
    # During motion the static estimator of 3.3 is far off; the filter is not.
    assert all(s["static_over_dynamic"] > 2 for s in summary.values())
    # The batch smoother reads the same log, past and future: more accurate than the filter.
    assert all(s["smoother"]["filter_over_smoother"] > 2 for s in summary.values())
