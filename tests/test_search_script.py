"""diagrams/search_study.py --quick writes Table 4.1, the figures and results."""

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_quick_run(tmp_path):
    result = subprocess.run([sys.executable, os.path.join(ROOT, "diagrams", "search_study.py"), "--quick",
                             "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    for name in ("fig_4_2_planar_policy.png", "fig_4_4_spatial_theta.png", "fig_4_5_alpha.png", "fig_4_6_beta.png",
                 "planar_views.png", "policy_physical_slab.png", "policy_virtual_forbid_S4.png",
                 "centring_occupancy.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG", name
    table = (tmp_path / "table_4_1.csv").read_text().splitlines()
    assert len(table) == 7 and table[0].split(",")[1:] == [f"S{s}" for s in range(1, 16)]
    for column in range(1, 16):  # every state's percentages sum to 100
        assert abs(sum(float(row.split(",")[column]) for row in table[1:]) - 100) < 0.5
    results = json.loads((tmp_path / "results.json").read_text())
    assert sorted(results["planar"]["goal_seeing_states"]) == ["S11", "S4", "S7"]
    assert min(results["planar"]["into_goal_probability"].values()) > 0.75
    assert results["physical_slab"]["max_invalid_probability"] < 0.005
    assert "planar: theta mean" in result.stdout
