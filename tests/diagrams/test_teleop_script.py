"""diagrams/teleoperation.py writes figures, CSV, summary, replay, block diagram and run.json."""

import csv
import json

import pytest
import yaml
from scripts import assert_report_builds, load_script

teleoperation = load_script("teleoperation")


@pytest.mark.slow
def test_unknown_obstacle_short_run(tmp_path, capsys):
    root, tmp_path = tmp_path, tmp_path / "teleoperation"
    teleoperation.main(
        ["unknown_obstacle", "--delay", "0.1", "--duration", "12", "--out", str(tmp_path)]
    )
    assert_report_builds(root)
    out, err = capsys.readouterr()
    base = tmp_path / "unknown_obstacle_delay100ms"
    for suffix in ("_forces.png", "_polar.png"):
        assert (tmp_path / f"unknown_obstacle_delay100ms{suffix}").read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.DictReader(open(f"{base}_signals.csv")))
    assert len(rows) > 1000 and "contact_force_N" in rows[0] and "force_3_2_N" in rows[0]
    summary = json.loads(open(f"{base}_summary.json").read())
    assert summary["finite"] and summary["max_cable_force_N"] <= 8.0
    assert (base.parent / f"{base.name}.html").stat().st_size > 100000
    text = (tmp_path / "teleoperation.svg").read_text()
    assert "<svg" in text and "impedance" in text and "link_master_to_slave" in text
    assert "obstacle_direction_error_deg" in out and "12.0 / 12.0 s simulated" in err
    assert (
        "http://" not in out + err and f"replay: {base}.html" in out
    )  # the saved page, not a dead URL
    assert (
        "e-" not in out.split("obstacle_direction_error_deg:")[1].splitlines()[0]
    )  # rounded for reading
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["quick"] is True  # shorter than the experiment: a check run, no verdict
    assert run["config"]["unknown_obstacle_delay100ms"]["quick"] is True
    teleoperation.main(["max_length", "--out", str(tmp_path), "--no-html", "--svg", ""])
    run = json.loads(
        (tmp_path / "run.json").read_text()
    )  # both runs of the directory, each with its flag
    assert run["config"]["max_length"]["quick"] is False and run["quick"] is True


@pytest.mark.slow
def test_a_run_repeats_from_its_printed_config(tmp_path, capsys):
    teleoperation.main(["known_obstacle", "--duration", "3", "--print-config"])
    text = capsys.readouterr().out
    assert yaml.safe_load(text.replace("!SweepIntent", ""))["duration"] == 3.0
    path = tmp_path / "run.yaml"
    path.write_text(text)
    first = teleoperation.main(
        ["--config", str(path), "--out", str(tmp_path / "a"), "--no-html", "--svg", ""]
    )
    second = teleoperation.main(
        ["--config", str(path), "--out", str(tmp_path / "b"), "--no-html", "--svg", ""]
    )
    assert first[0].summary["max_cable_force_N"] == second[0].summary["max_cable_force_N"] > 0
    assert (tmp_path / "a" / "known_obstacle_summary.json").exists()


def test_rejects_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        teleoperation.main(["max_length", "--delay", "-1", "--out", str(tmp_path)])
    assert exit_info.value.code == 2 and "--delay" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("impedance: {force_limit: -1.0}\n")
    with pytest.raises(ValueError, match="force_limit"):
        teleoperation.main(["--config", str(bad), "--out", str(tmp_path)])
