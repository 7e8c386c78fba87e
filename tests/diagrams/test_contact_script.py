"""diagrams/contact.py --quick writes its figures, results and run.json, and records its runs;
the wall holds the robot with bounded forces."""

import json

from scripts import load_script

demo = load_script("contact")


def test_quick_run(tmp_path):
    out = tmp_path / "contact"
    results = demo.main(["--quick", "--out", str(out), "--bag", str(tmp_path / "bags")])
    for name in (
        "contact_shapes",
        "contact_forces",
        "contact_wrap_mujoco",
        "contact_grasp",
        "contact_proximal",
    ):
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "results.json").read_text()) == json.loads(json.dumps(results))
    assert json.loads((out / "run.json").read_text())["quick"] is True
    wrap, grasp = results.pop("wrap_vs_mujoco"), results.pop("grasp")
    proximal = results.pop("proximal_contact")
    assert proximal["model_mediated"]["max_felt_proximal_N"] < 1e-9
    assert proximal["proximal_model"]["max_felt_proximal_N"] > 0.05
    assert wrap["error_rad"] <= 0.02
    assert 0.8 <= grasp["ratio_to_closed_form"] <= 1.2
    for name, result in results.items():
        assert result["contacts"] >= 1, name
        assert 0.0 < result["max_force_N"] <= 100.0, name
    bags = sorted(p.name for p in (tmp_path / "bags").iterdir())
    # The Tendril's two runs, and the three teleoperated runs of the proximal contact.
    assert bags[:2] == ["contact_wall", "contact_wrap"]
    assert len(bags) == 5 and all(b.startswith("proximal_contact_") for b in bags[2:])
