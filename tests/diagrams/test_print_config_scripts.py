"""Every diagrams/ script takes --print-config and --config (the two that lacked them)."""

import pytest
from scripts import load_script


@pytest.mark.parametrize("name", ["mmt_stability", "browser_operator"])
def test_print_config_round_trips_and_bad_values_name_the_field(name, tmp_path, capsys):
    main = load_script(name).main
    try:
        main(["--print-config"])
    except SystemExit as stop:
        assert stop.code == 0
    printed = capsys.readouterr().out
    assert printed.strip()
    path = tmp_path / "run.yaml"
    path.write_text(printed)
    try:
        main(["--config", str(path), "--print-config"])
    except SystemExit as stop:
        assert stop.code == 0
    assert capsys.readouterr().out == printed
    bad = tmp_path / "bad.yaml"
    bad.write_text("delay: -1.0\n" if name == "browser_operator" else "rates: [0.0]\n")
    with pytest.raises((ValueError, SystemExit)) as raised:
        main(["--config", str(bad), "--print-config"])
    if raised.type is SystemExit:
        assert raised.value.code != 0
        assert "delay" in capsys.readouterr().err
    else:
        assert "rates[0]" in str(raised.value)
