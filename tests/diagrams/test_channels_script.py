"""diagrams/channels.py --quick: the three channels in experiment 3 and the failure modes."""

import csv
import json

import pytest
from scripts import load_script

from continuum_drake.config_io import load_config
from continuum_drake.experiments.channels import METRICS, ChannelStudy


@pytest.mark.slow
def test_quick_channels_run(tmp_path, capsys):
    out = tmp_path / "channels"
    load_script("channels").main(["--out", str(out), "--quick"])
    printed = capsys.readouterr().out
    assert "model_mediated" in printed and "moving_obstacle" in printed
    rows = {r["channel"]: r for r in csv.DictReader(open(out / "channels.csv"))}
    assert set(rows) == {"direct", "wave", "model_mediated"} and set(METRICS) <= set(rows["direct"])
    assert all(r["stable"] == "True" for r in rows.values())
    # Rendered locally, the model-mediated wall is felt far harder and stiffer than the others.
    assert float(rows["model_mediated"]["felt_contact_force_N"]) > 10 * float(
        rows["direct"]["felt_contact_force_N"]
    )
    assert float(rows["model_mediated"]["felt_contact_stiffness_N_per_m"]) > 20 * float(
        rows["wave"]["felt_contact_stiffness_N_per_m"]
    )
    for name in ("channels.png", "failures.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["failures"]) == {"moving_obstacle", "second_obstacle"}
    assert len(summary["update_stability"]) == 2 and all(
        r["stable"] for r in summary["update_stability"]
    )
    record = json.loads((out / "run.json").read_text())
    assert record["quick"] is True
    assert load_config(ChannelStudy, data=record["config"]) == ChannelStudy.quick_study()


def test_bad_settings_name_the_field(tmp_path, capsys):
    config = tmp_path / "bad.yaml"
    config.write_text("channels: [carrier_pigeon]\n")
    with pytest.raises(SystemExit):
        load_script("channels").main(["--config", str(config), "--out", str(tmp_path / "x")])
    assert "channels" in capsys.readouterr().err
