"""diagrams/estimator_validation.py --quick writes its CSV and figures with sane numbers."""

import csv
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_quick_validation_run(tmp_path):
    result = subprocess.run([sys.executable, os.path.join(ROOT, "diagrams", "estimator_validation.py"),
                             "--out", str(tmp_path), "--quick"], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    rows = list(csv.DictReader(open(tmp_path / "errors.csv")))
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
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    assert "[4/4] dynamic" in result.stderr
