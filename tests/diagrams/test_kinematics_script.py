"""diagrams/kinematics_demo.py: its settings (KinematicsShapes) round-trip through --print-config /
--config, and a configured shape is drawn."""

import json

import numpy as np
import pytest
from scripts import load_script

from continuum_drake.config_io import load_config
from continuum_drake.experiments.kinematics_shapes import KinematicsShapes, allen_configurations


def test_default_shapes_are_the_demo_shapes():
    shapes = allen_configurations()
    s = 0.19
    np.testing.assert_allclose(shapes["straight"], [[0, 0, s]] * 3, atol=1e-15)
    np.testing.assert_allclose(shapes["C bend"][:, 1], np.pi / 3, rtol=1e-14)
    np.testing.assert_allclose(shapes["S bend"][1], [0, -np.pi / 2, s], atol=1e-14)


def test_print_config_round_trips_and_a_configured_shape_is_drawn(tmp_path, capsys):
    main = load_script("kinematics_demo").main
    with pytest.raises(SystemExit) as exit_info:
        main(["--print-config"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    config = tmp_path / "shapes.yaml"
    config.write_text(text)
    assert load_config(KinematicsShapes, filename=str(config)) == KinematicsShapes()

    config.write_text(
        "shapes:\n- name: hook\n  sections:\n  - {}\n  - {}\n  - {bend_deg: 90, extension: -1}\n"
    )
    main(["--config", str(config), "--quick", "--out", str(tmp_path)])
    assert "hook" in capsys.readouterr().out
    assert (tmp_path / "kinematics_demo.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "run.json").read_text())["quick"] is True

    config.write_text("shapes:\n- name: hook\n  sections:\n  - {}\n  - {}\n  - {extension: 2}\n")
    with pytest.raises(SystemExit) as exit_info:
        main(["--config", str(config)])
    assert exit_info.value.code == 2 and "extension" in capsys.readouterr().err
