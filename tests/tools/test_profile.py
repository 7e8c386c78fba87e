"""``make profile`` (``tools.profile``): a script run under pyinstrument leaves its interactive
view, its call tree and a table whose top row is the function that took the time."""

import pytest

from continuum_drake.tools.profile import main, profile_script

SCRIPT = """
import sys
import time


def busy(seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


busy(0.3)
sys.exit(int(sys.argv[1]))
"""


def test_the_function_that_takes_the_time_tops_the_table(tmp_path):
    script = tmp_path / "slow_script.py"
    script.write_text(SCRIPT)
    written = profile_script(str(script), ["3"], str(tmp_path / "profile"))
    assert written["exit"] == 3 and written["seconds"] >= 0.3
    assert "<html" in (tmp_path / "profile" / "slow_script.html").read_text().lower()
    assert "busy" in (tmp_path / "profile" / "slow_script.txt").read_text()
    table = (tmp_path / "profile" / "slow_script_functions.md").read_text().splitlines()
    top = table[6]  # title, blank, wall time, blank, header, rule, first row
    assert top.startswith("| `busy (slow_script.py)`"), table[:8]
    share = float(top.split("|")[3].strip().rstrip(" %"))
    assert share > 50


def test_a_missing_script_is_named(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path), str(tmp_path / "nope.py")])
    assert "nope.py" in capsys.readouterr().err
