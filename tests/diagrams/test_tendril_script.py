"""diagrams/tendril.py --quick writes its figures, table and run.json, and records its runs."""

import json

import pytest
from bag_readers import read_with_mcap
from scripts import load_script

tendril = load_script("tendril")


@pytest.mark.slow
def test_quick_run(tmp_path, capsys):
    out = tmp_path / "tendril"
    results = tendril.main(["--quick", "--out", str(out), "--bag", str(tmp_path / "bags")])
    for name in (
        "statics_vs_mujoco",
        "tension_shape",
        "tip_load",
        "friction_hysteresis",
        "kmf_inspection",
    ):
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    table = (out / "results.md").read_text()
    assert "largest static tip difference against MuJoCo" in table
    assert results["statics"]["largest"] < 0.005
    # displacement control holds the shape stiffer than tension control
    runs = results["runs"]
    assert runs["displacement"]["tip_deflection_m"] < runs["tension"]["tip_deflection_m"]
    assert json.loads((out / "run.json").read_text())["quick"] is True
    for summary in results["teleoperation"].values():
        assert summary["finite"] and summary["max_cable_force_N"] >= 0
    inspection = results["inspection"]
    assert inspection["reached"] == 1 and inspection["tip_errors_mm"][0] < 10
    assert inspection["view_offsets"][0] < 0.05
    bags = sorted(p.name for p in (tmp_path / "bags").iterdir())
    assert bags[:5] == [
        "tendril_hysteresis_mu0",
        "tendril_hysteresis_mu0.15",
        "tendril_kmf_inspection_1points",
        "tendril_tip_load_displacement",
        "tendril_tip_load_tension",
    ]
    # the two experiment-3 runs (the second one's folder numbered by run_recording)
    assert len(bags) == 7 and all(
        b.startswith("unknown_obstacle_direct_delay100ms") for b in bags[5:]
    )
    messages, types = read_with_mcap(tmp_path / "bags" / "tendril_tip_load_tension")
    assert types["/signals/tensions"] == "continuum_drake_msgs/msg/NamedVector"
    assert len(messages["/joint_states"]) > 10
    assert "hysteresis loop width" in capsys.readouterr().out


def test_print_config_loads_back_and_bad_values_name_the_field(tmp_path, capsys):
    with pytest.raises(SystemExit):
        tendril.main(["--quick", "--print-config"])
    path = tmp_path / "study.yaml"
    path.write_text(capsys.readouterr().out)
    with pytest.raises(SystemExit):
        tendril.main(["--config", str(path), "--print-config"])
    assert capsys.readouterr().out == path.read_text()
    path.write_text("tendril:\n  control: pressure\n")
    with pytest.raises(ValueError, match="control"):
        tendril.main(["--config", str(path), "--print-config"])
