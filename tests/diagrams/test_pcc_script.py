"""diagrams/pcc_step_response.py writes its figures, replay, CSV and block diagram; its settings
(PccStepStudy) round-trip through --print-config / --config."""

import csv
import json

import pytest
from bag_readers import read_with_rosbags
from scripts import assert_report_builds, load_script

from continuum_drake.config_io import load_config, save_config
from continuum_drake.experiments.pcc_steps import PccStepStudy


@pytest.mark.slow
def test_quick_run_writes_every_artifact(tmp_path, capsys):
    out = tmp_path / "pcc"
    bags = tmp_path / "bags"
    load_script("pcc_step_response").main(["--quick", "--out", str(out), "--bag", str(bags)])
    assert_report_builds(tmp_path)
    captured = capsys.readouterr()
    for suffix in ("_joints.png", "_backbone.png"):
        assert (out / f"exp4{suffix}").read_bytes()[:4] == b"\x89PNG"
    assert (out / "exp4.html").stat().st_size > 10000
    rows = list(csv.DictReader(open(out / "exp4_steady_state.csv")))
    assert [r["joint"] for r in rows] == ["u1", "v1", "u2", "v2", "u3", "v3", "u4", "v4"]
    assert max(abs(float(r["static_residual_Nm"])) for r in rows) < 1e-6
    assert float(rows[7]["tau_final_Nm"]) == 1.0
    svg = (out / "pcc_step_response.svg").read_text()
    assert "<svg" in svg and "plant" in svg
    assert "exp4" in captured.out and "[1/1]" in captured.err
    record = json.loads((out / "run.json").read_text())
    assert record["quick"] is True and record["config"] == save_config(PccStepStudy.quick_study())
    messages, types = read_with_rosbags(bags / "exp4_pcc")  # --bag: the run's states at 100 Hz
    assert types["/joint_states"] == "sensor_msgs/msg/JointState"
    assert len(messages["/tf"]) == len(messages["/joint_states"]) > 100


def test_print_config_round_trips_and_bad_values_name_the_field(tmp_path, capsys):
    main = load_script("pcc_step_response").main
    with pytest.raises(SystemExit) as exit_info:
        main(["--print-config"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert "integration_scheme: radau3" in text
    config = tmp_path / "pcc.yaml"
    config.write_text(text)
    loaded = load_config(
        PccStepStudy, filename=str(config)
    )  # SimulatorConfig has no ==: compare the YAML
    assert (
        save_config(loaded) == save_config(PccStepStudy())
        and loaded.simulator.max_step_size == 0.05
    )
    with pytest.raises(SystemExit):
        main(["--config", str(config), "--print-config"])
    assert capsys.readouterr().out == text
    with pytest.raises(SystemExit):  # the overrides are part of the printed settings
        main(
            [
                "--config",
                str(config),
                "--only",
                "exp1",
                "exp5_damped",
                "--duration",
                "8",
                "--print-config",
            ]
        )
    overridden = load_config(PccStepStudy, data=capsys.readouterr().out)
    assert overridden.experiments == ["exp1", "exp5_damped"] and overridden.duration == 8.0

    bad = tmp_path / "bad.yaml"
    for yaml, field in (
        ("duration: 4.0\n", "duration"),
        ("simulator: {integration_scheme: rk99}\n", "simulator.integration_scheme"),
    ):
        bad.write_text(yaml)
        with pytest.raises(SystemExit) as exit_info:
            main(["--config", str(bad), "--out", str(tmp_path / "never")])
        assert exit_info.value.code == 2 and field in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["--out", str(tmp_path / "never"), "--only", "exp99"])
    error = capsys.readouterr().err
    assert exit_info.value.code == 2 and "exp99" in error and "experiments" in error
    assert not (tmp_path / "never").exists()
