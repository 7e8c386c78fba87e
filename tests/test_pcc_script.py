"""diagrams/pcc_step_response.py writes its figures, replay, CSV and block diagram."""

import csv
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_short_run_writes_every_artifact(tmp_path):
    svg = tmp_path / "diagram.svg"
    result = subprocess.run(
        [sys.executable, os.path.join(ROOT, "diagrams", "pcc_step_response.py"), "--out", str(tmp_path),
         "--only", "exp4", "--duration", "12", "--svg", str(svg)],
        capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    for suffix in ("_joints.png", "_backbone.png"):
        assert (tmp_path / f"exp4{suffix}").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "exp4.html").stat().st_size > 10000
    rows = list(csv.DictReader(open(tmp_path / "exp4_steady_state.csv")))
    assert [r["joint"] for r in rows] == ["u1", "v1", "u2", "v2", "u3", "v3", "u4", "v4"]
    assert max(abs(float(r["static_residual_Nm"])) for r in rows) < 1e-6
    assert float(rows[7]["tau_final_Nm"]) == 1.0
    assert "<svg" in svg.read_text() and "plant" in svg.read_text()
    assert "exp4" in result.stdout and "[1/1]" in result.stderr


def test_bad_arguments_are_rejected(tmp_path):
    result = subprocess.run([sys.executable, os.path.join(ROOT, "diagrams", "pcc_step_response.py"),
                             "--out", str(tmp_path), "--only", "exp99"], capture_output=True, text=True)
    assert result.returncode == 2 and "exp99" not in os.listdir(tmp_path) and "matched no experiment" in result.stderr
