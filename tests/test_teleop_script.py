"""diagrams/teleoperation.py writes figures, CSV, summary, replay and the block diagram."""

import csv
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_unknown_obstacle_short_run(tmp_path):
    svg = tmp_path / "teleoperation.svg"
    result = subprocess.run([sys.executable, os.path.join(ROOT, "diagrams", "teleoperation.py"), "unknown_obstacle",
                             "--delay", "0.1", "--duration", "12", "--out", str(tmp_path), "--svg", str(svg)],
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    base = tmp_path / "unknown_obstacle_delay100ms"
    for suffix in ("_forces.png", "_polar.png"):
        assert (tmp_path / f"unknown_obstacle_delay100ms{suffix}").read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.DictReader(open(f"{base}_signals.csv")))
    assert len(rows) > 1000 and "contact_force_N" in rows[0] and "force_3_2_N" in rows[0]
    summary = json.loads(open(f"{base}_summary.json").read())
    assert summary["finite"] and summary["max_cable_force_N"] <= 8.0
    assert os.path.getsize(f"{base}.html") > 100000
    text = svg.read_text()
    assert "<svg" in text and "impedance" in text and "link_master_to_slave" in text
    assert "obstacle_direction_error_deg" in result.stdout and "12.0 / 12.0 s simulated" in result.stderr


def test_rejects_bad_arguments(tmp_path):
    result = subprocess.run([sys.executable, os.path.join(ROOT, "diagrams", "teleoperation.py"), "max_length",
                             "--delay", "-1", "--out", str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 2 and "--delay" in result.stderr
