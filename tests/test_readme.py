"""The README's code runs as printed."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow
def test_swap_example_runs_and_both_plants_agree():
    readme = open(os.path.join(ROOT, "README.md")).read()
    block = readme.split("<!-- swap-example:begin -->\n```python\n")[1].split("```\n<!-- swap-example:end -->")[0]
    result = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    lines = dict(line.split(" ", 1) for line in result.stdout.strip().splitlines())
    assert set(lines) == {"pcc", "multibody"}
    pcc = [float(x) for x in lines["pcc"].strip("[] ").split()]
    mbp = [float(x) for x in lines["multibody"].strip("[] ").split()]
    assert max(abs(a - b) for a, b in zip(pcc, mbp)) < 1e-3 and max(map(abs, pcc)) > 0.01
