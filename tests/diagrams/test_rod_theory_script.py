"""diagrams/rod_theory.py --quick: the convergence tables, figures and the PyElastica comparison."""

import json

import pytest
from scripts import load_script

from continuum_drake.config_io import load_config
from continuum_drake.experiments.rod_validation import RodStudy


@pytest.mark.slow
def test_quick_rod_theory_run(tmp_path, capsys):
    out = tmp_path / "rod_theory"
    load_script("rod_theory").main(["--out", str(out), "--quick"])
    printed = capsys.readouterr().out
    assert "statics weight" in printed and "PyElastica, 40 elements" in printed
    for name in ("statics.png", "shapes.png", "frequencies.png", "dynamics.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    summary = json.loads((out / "summary.json").read_text())
    midpoint = summary["statics"]["weight"]["midpoint"]
    assert midpoint["segments"] == [2, 4, 8] and min(midpoint["observed_order"]) > 1.8
    assert max(summary["statics"]["weight"]["base"]["observed_order"]) < 1.2
    assert {run["run"] for run in summary["dynamics"]} >= {
        "PyElastica, 20 elements",
        "PCC midpoint, 8 segments",
    }
    fit = summary["fit_to_pyelastica"][-1]
    assert abs(fit["k_v_over_2EI_per_L"] - 1) < 0.1
    record = json.loads((out / "run.json").read_text())
    assert record["quick"] is True
    assert load_config(RodStudy, data=record["config"]) == RodStudy.quick_study()


def test_bad_settings_name_the_field(tmp_path, capsys):
    config = tmp_path / "bad.yaml"
    config.write_text("segments: [0]\n")
    with pytest.raises(SystemExit):
        load_script("rod_theory").main(["--config", str(config), "--out", str(tmp_path / "x")])
    assert "segments" in capsys.readouterr().err
