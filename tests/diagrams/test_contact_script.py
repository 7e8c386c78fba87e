"""diagrams/contact.py --quick writes its figures, results and run.json, and records its runs;
the wall holds the robot with bounded forces."""

import json

from scripts import load_script

demo = load_script("contact")


def test_quick_run(tmp_path):
    out = tmp_path / "contact"
    results = demo.main(["--quick", "--out", str(out), "--bag", str(tmp_path / "bags")])
    for name in ("contact_shapes", "contact_forces", "contact_wrap_mujoco", "contact_grasp"):
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "results.json").read_text()) == json.loads(json.dumps(results))
    assert json.loads((out / "run.json").read_text())["quick"] is True
    wrap, grasp = results.pop("wrap_vs_mujoco"), results.pop("grasp")
    assert wrap["error_rad"] <= 0.02
    assert 0.8 <= grasp["ratio_to_closed_form"] <= 1.2
    for name, result in results.items():
        assert result["contacts"] >= 1, name
        assert 0.0 < result["max_force_N"] <= 100.0, name
    bags = sorted(p.name for p in (tmp_path / "bags").iterdir())
    assert bags == ["contact_wall", "contact_wrap"]
