"""diagrams/planning.py --quick plans and executes Fig. 2.14's case and compares the planners."""

import csv
import json

import pytest
from scripts import assert_report_builds, load_script

from continuum_drake.config_io import load_config
from continuum_drake.experiments.planning_study import PlanningStudy


@pytest.mark.slow
def test_quick_planning_run(tmp_path, capsys):
    out = tmp_path / "planning"
    load_script("planning").main(["--out", str(out), "--quick"])
    assert_report_builds(tmp_path, read=False)
    captured = capsys.readouterr()
    assert "collision free: True" in captured.out and "RRTConnect" in captured.out
    rows = list(csv.DictReader(open(out / "planners.csv")))
    assert {r["planner"] for r in rows} == {"RRT", "RRTConnect", "RRTstar"}
    assert len(rows) == 3 * PlanningStudy.quick_study().pairs
    solved = [r for r in rows if r["success"] == "True"]
    assert solved and all(r["executed_free"] == "True" for r in solved)
    for name in ("figure.png", "planners.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert b"<html" in (out / "replay.html").read_bytes()[:2000].lower()
    record = json.loads((out / "run.json").read_text())
    assert record["quick"] is True
    assert load_config(PlanningStudy, data=record["config"]) == PlanningStudy.quick_study()


def test_bad_settings_name_the_field(tmp_path, capsys):
    config = tmp_path / "bad.yaml"
    config.write_text("pairs: 0\n")
    with pytest.raises(SystemExit):
        load_script("planning").main(["--config", str(config), "--out", str(tmp_path / "x")])
    assert "pairs" in capsys.readouterr().err
