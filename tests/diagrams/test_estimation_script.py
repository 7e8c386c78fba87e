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
    summary = json.loads((out / "summary.json").read_text())
    assert (out / "tracking.png").stat().st_size > 10_000
    assert json.loads((out / "run.json").read_text())["quick"] is True
    right, wrong = summary["plant_model"], summary["perturbed_model"]
    assert right["rms_q_error_rad"] < 3e-3 < wrong["rms_q_error_rad"] < 0.05
    assert len(right["normalised_q_error"]) == 12
    assert 0.0 <= right["nees_within_95"] <= 1.0
    # During motion the static estimator of 3.3 is far off; the filter is not.
    assert right["static_over_dynamic"] > 3 and wrong["static_rms_q_error_rad"] > 0
