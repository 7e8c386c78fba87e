"""diagrams/delay_stability.py --quick writes its maps and results."""

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_quick_run(tmp_path):
    result = subprocess.run([sys.executable, os.path.join(ROOT, "diagrams", "delay_stability.py"), "--quick",
                             "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    for name in ("map_delay_Ce.png", "map_Ce_Cde.png", "critical_delay.png", "autodiff_check.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    results = json.loads((tmp_path / "results.json").read_text())
    assert 300 < results["largest_stable_C_e_at_0.1s"] < 700
    rho = results["rho_delay_Ce"]
    assert len(rho) == 5 and len(rho[0]) == 5 and min(min(r) for r in rho) > 0
    max_length = results["max_length_at_that_C_e"]
    assert min(max_length["with_13cm_limit"]["final_distal_forces_N"]) > 3.0  # the local virtual limit
    assert max(max_length["slave_error_only"]["final_distal_forces_N"]) < 0.5  # C_e e alone is small
    assert results["autodiff_check"]["max_relative_mismatch"] < 1e-10
    walls = results["passive_wall_stiffness"]
    assert walls["local_2500Hz_N_per_m"] / walls["over_link_26Hz_N_per_m"] > 90  # 2500 / 26
    assert "largest C_e stable at 0.1 s one-way delay" in result.stdout
