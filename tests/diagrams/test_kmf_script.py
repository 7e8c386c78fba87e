"""diagrams/kmf_tracking.py --quick writes its figure, CSV, table and run.json."""

import csv
import json

import pytest
from bag_readers import read_with_mcap
from scripts import assert_report_builds, load_script

kmf_tracking = load_script("kmf_tracking")


@pytest.mark.slow
def test_quick_run(tmp_path, capsys):
    root, tmp_path = tmp_path, tmp_path / "kmf"
    kmf_tracking.main(["--quick", "--out", str(tmp_path), "--bag", str(root / "bags")])
    assert_report_builds(root)
    out = capsys.readouterr().out
    assert (tmp_path / "3dof_line.png").read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    assert len(rows) == 1 and rows[0]["goals_reached"] == "5"
    assert "3dof line" in out
    table = (tmp_path / "results.md").read_text()
    assert "| 3dof line | 1 | 5-5 of 5 |" in table
    assert json.loads((tmp_path / "run.json").read_text())["quick"] is True
    (bag,) = (root / "bags").iterdir()  # --bag: the one run's bag, read by mcap
    messages, types = read_with_mcap(bag)
    assert types["/signals/pressures"] == "continuum_drake_msgs/msg/NamedVector"
    assert len(messages["/joint_states"]) == len(messages["/signals/goal_index"]) > 100


def test_print_config_loads_back_and_bad_values_name_the_field(tmp_path, capsys):
    with pytest.raises(SystemExit):
        kmf_tracking.main(["--quick", "--print-config"])
    path = tmp_path / "study.yaml"
    path.write_text(capsys.readouterr().out)
    with pytest.raises(SystemExit):
        kmf_tracking.main(["--config", str(path), "--print-config"])
    assert capsys.readouterr().out == path.read_text()
    path.write_text("seeds: 0\n")
    with pytest.raises(ValueError, match="seeds"):
        kmf_tracking.main(["--config", str(path)])
