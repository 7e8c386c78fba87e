"""diagrams/kmf_tracking.py --quick writes its figure and CSV."""

import csv
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_quick_run(tmp_path):
    result = subprocess.run([sys.executable, os.path.join(ROOT, "diagrams", "kmf_tracking.py"), "--quick",
                             "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "3dof_line.png").read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    assert len(rows) == 1 and rows[0]["goals_reached"] == "5"
    assert "3dof line" in result.stdout
    table = (tmp_path / "results.md").read_text()
    assert "| 3dof line | 1 | 5-5 of 5 |" in table
