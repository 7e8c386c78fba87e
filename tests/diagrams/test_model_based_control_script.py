"""diagrams/model_based_control.py --quick writes its figures, table, rows and run.json, and
records its runs; the rows rank as the controllers should."""

import json

import pytest
from scripts import load_script

study = load_script("model_based_control")


@pytest.mark.slow
def test_quick_run(tmp_path):
    out = tmp_path / "mbc"
    rows = study.main(["--quick", "--out", str(out), "--bag", str(tmp_path / "bags")])
    for name in ("tip_paths", "tip_errors", "distal_step"):
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert "| lemniscate | mpc | nominal |" in (out / "results.md").read_text()
    assert json.loads((out / "rows.json").read_text()) == json.loads(json.dumps(rows))
    assert json.loads((out / "run.json").read_text())["quick"] is True

    def row(path, controller, condition):
        return next(
            r
            for r in rows
            if (r["path"], r["controller"], r["condition"]) == (path, controller, condition)
        )

    kmf = row("lemniscate", "kmf", "model-free")
    pd, mpc = row("lemniscate", "pd", "nominal"), row("lemniscate", "mpc", "nominal")
    assert mpc["rms_m"] < pd["rms_m"] < kmf["rms_m"]
    assert mpc["solve_ms_p99"] > 0
    step = {c: row("distal step", c, "nominal") for c in ("pd", "reaction_cancelling")}
    assert step["reaction_cancelling"]["proximal_peak_rad"] < 0.2 * step["pd"]["proximal_peak_rad"]
    tendon = row("tendril circle", "tendon_controller", "nominal")
    assert row("tendril circle", "mpc", "nominal")["rms_m"] < tendon["rms_m"]
    assert row("tendril circle", "reaction_cancelling", "nominal")["rms_m"] < tendon["rms_m"]
    assert row("tendril circle", "kmf", "model-free")["goals_reached"] >= 1
    tendril_step = {
        c: row("tendril distal step", c, "nominal")["proximal_peak_rad"]
        for c in ("tendon_controller", "reaction_cancelling")
    }
    assert tendril_step["reaction_cancelling"] < 0.3 * tendril_step["tendon_controller"]
    bags = sorted(p.name for p in (tmp_path / "bags").iterdir())
    assert "model_based_mpc_lemniscate_nominal" in bags and "distal_step_pd_none" in bags
    assert "tendril_mpc_circle_nominal" in bags
