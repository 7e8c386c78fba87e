"""diagrams/delay_stability.py --quick writes its maps, results and run.json."""

import json

import pytest
from scripts import assert_report_builds, load_script

delay_stability = load_script("delay_stability")


@pytest.mark.slow
def test_quick_run(tmp_path, capsys):
    root, tmp_path = tmp_path, tmp_path / "delay_stability"
    delay_stability.main(["--quick", "--out", str(tmp_path)])
    assert_report_builds(root, read=False)  # its rows need the validation a quick run skips
    out = capsys.readouterr().out
    for name in ("map_delay_Ce.png", "map_Ce_Cde.png", "critical_delay.png", "autodiff_check.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    results = json.loads((tmp_path / "results.json").read_text())
    assert 300 < results["largest_stable_C_e_at_0.1s"] < 700
    rho = results["rho_delay_Ce"]
    assert len(rho) == 5 and len(rho[0]) == 5 and min(min(r) for r in rho) > 0
    max_length = results["max_length_at_that_C_e"]
    assert (
        min(max_length["with_13cm_limit"]["final_distal_forces_N"]) > 3.0
    )  # the local virtual limit
    assert (
        max(max_length["slave_error_only"]["final_distal_forces_N"]) < 0.5
    )  # C_e e alone is small
    assert results["autodiff_check"]["max_relative_mismatch"] < 1e-10
    walls = results["passive_wall_stiffness"]
    assert walls["local_2500Hz_N_per_m"] / walls["over_link_26Hz_N_per_m"] > 90  # 2500 / 26
    assert "largest C_e stable at 0.1 s one-way delay" in out
    assert json.loads((tmp_path / "run.json").read_text())["quick"] is True


def test_print_config_loads_back_and_bad_values_name_the_field(tmp_path, capsys):
    with pytest.raises(SystemExit):
        delay_stability.main(["--print-config"])
    path = tmp_path / "study.yaml"
    path.write_text(capsys.readouterr().out)
    assert "!ValidationPoint" in path.read_text() or "validation:" in path.read_text()
    with pytest.raises(SystemExit):
        delay_stability.main(["--config", str(path), "--print-config"])
    assert capsys.readouterr().out == path.read_text()
    path.write_text("max_C_e: 50.0\n")
    with pytest.raises(ValueError, match="max_C_e"):
        delay_stability.main(["--config", str(path)])
