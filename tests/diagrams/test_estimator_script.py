"""diagrams/estimator_validation.py --quick writes its CSV and figures with sane numbers; its
settings (EstimatorValidation) round-trip through --print-config / --config."""

import csv
import json

import pytest
from scripts import assert_report_builds, load_script

from continuum_drake.config_io import load_config
from continuum_drake.experiments.estimator_validation import EstimatorValidation


@pytest.mark.slow
def test_quick_validation_run(tmp_path, capsys):
    out = tmp_path / "estimator"
    load_script("estimator_validation").main(["--out", str(out), "--quick"])
    assert_report_builds(tmp_path)
    captured = capsys.readouterr()
    rows = list(csv.DictReader(open(out / "errors.csv")))
    worst = {}
    for r in rows:
        key = (r["category"], r["method"])
        worst[key] = max(worst.get(key, 0.0), float(r["mid_error_rad"]), float(r["tip_error_rad"]))
    assert worst[("equal torque (planar)", "joint")] < 1e-6
    assert worst[("equal torque (planar)", "sequential")] < 1e-6
    assert worst[("spatial", "joint")] < 1e-6 < worst[("spatial", "sequential")]
    assert worst[("under-actuated S", "joint")] > 0.1  # internal torques are invisible to it
    assert worst[("dynamic", "joint")] > 1e-3  # static assumption breaks during motion
    for name in ("errors.png", "dynamic.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert "[4/4] dynamic" in captured.err and "worst error [rad]" in captured.out
    record = json.loads((out / "run.json").read_text())
    assert record["quick"] is True
    assert (
        load_config(EstimatorValidation, data=record["config"]) == EstimatorValidation.quick_study()
    )


def test_print_config_round_trips_and_bad_values_name_the_field(tmp_path, capsys):
    main = load_script("estimator_validation").main
    with pytest.raises(SystemExit) as exit_info:
        main(["--print-config"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    config = tmp_path / "estimator.yaml"
    config.write_text(text)
    assert load_config(EstimatorValidation, filename=str(config)) == EstimatorValidation()
    with pytest.raises(SystemExit):
        main(["--config", str(config), "--print-config"])
    assert capsys.readouterr().out == text

    bad = tmp_path / "bad.yaml"
    bad.write_text("dynamic_duration: 3.0\n")  # before the step at 5 s
    with pytest.raises(SystemExit) as exit_info:
        main(["--config", str(bad), "--out", str(tmp_path / "never")])
    assert exit_info.value.code == 2 and "dynamic_duration" in capsys.readouterr().err
    bad.write_text("cases:\n- {category: spatial, name: short, torques: [1, 2]}\n")
    with pytest.raises(SystemExit):
        main(["--config", str(bad), "--out", str(tmp_path / "never")])
    assert "'short' torques" in capsys.readouterr().err
    assert not (tmp_path / "never").exists()
