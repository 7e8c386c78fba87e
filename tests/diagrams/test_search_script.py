"""diagrams/search_study.py --quick writes Table 4.1, the figures and results; its settings
(SearchStudy) round-trip through --print-config / --config."""

import json

import pytest
from scripts import assert_report_builds, load_script

from continuum_drake.config_io import load_config
from continuum_drake.experiments.search_studies import SearchStudy


@pytest.mark.slow
def test_quick_run(tmp_path, capsys):
    out = tmp_path / "search"
    load_script("search_study").main(["--quick", "--out", str(out), "--meshcat"])
    assert_report_builds(tmp_path)
    stdout = capsys.readouterr().out
    for name in (
        "fig_4_2_planar_policy.png",
        "fig_4_4_spatial_theta.png",
        "fig_4_5_alpha.png",
        "fig_4_6_beta.png",
        "planar_views.png",
        "policy_physical_slab.png",
        "policy_virtual_forbid_S4.png",
        "centring_occupancy.png",
    ):
        assert (out / name).read_bytes()[:4] == b"\x89PNG", name
    table = (out / "table_4_1.csv").read_text().splitlines()
    assert len(table) == 7 and table[0].split(",")[1:] == [f"S{s}" for s in range(1, 16)]
    for column in range(1, 16):  # every state's percentages sum to 100
        assert abs(sum(float(row.split(",")[column]) for row in table[1:]) - 100) < 0.5
    results = json.loads((out / "results.json").read_text())
    assert sorted(results["planar"]["goal_seeing_states"]) == ["S11", "S4", "S7"]
    assert min(results["planar"]["into_goal_probability"].values()) > 0.75
    assert results["physical_slab"]["max_invalid_probability"] < 0.005
    assert "planar: theta mean" in stdout and "search_states.html" in stdout
    assert "<svg" in (out / "search_scene.svg").read_text()
    assert (out / "search_states.html").stat().st_size > 10000
    record = json.loads((out / "run.json").read_text())
    assert (
        record["quick"] is True
        and load_config(SearchStudy, data=record["config"]) == SearchStudy.quick_study()
    )


def test_print_config_round_trips_and_bad_values_name_the_field(tmp_path, capsys):
    main = load_script("search_study").main
    with pytest.raises(SystemExit) as exit_info:
        main(["--quick", "--print-config"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    config = tmp_path / "search.yaml"
    config.write_text(text)
    assert load_config(SearchStudy, filename=str(config)) == SearchStudy.quick_study()
    with pytest.raises(SystemExit):
        main(["--config", str(config), "--print-config"])
    assert capsys.readouterr().out == text

    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("planar_iterations: 1500", "planar_iterations: 0"))
    with pytest.raises(SystemExit) as exit_info:
        main(["--config", str(bad), "--out", str(tmp_path / "never")])
    assert exit_info.value.code == 2 and "planar_iterations" in capsys.readouterr().err
    assert not (tmp_path / "never").exists()
