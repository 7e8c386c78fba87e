"""The README's quickstart and docs/components.md's swap example run as printed."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def code_block(path, name):
    text = open(os.path.join(ROOT, path)).read()
    return text.split(f"<!-- {name}:begin -->\n```python\n")[1].split(f"```\n<!-- {name}:end -->")[
        0
    ]


@pytest.mark.slow
def test_quickstart_runs_and_draws_the_plant(tmp_path):
    result = subprocess.run(
        [sys.executable, "-c", code_block("README.md", "quickstart")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "quickstart.png").read_bytes()[:4] == b"\x89PNG"
    bends = result.stdout.split("section bends [rad]:")[1].splitlines()[0]
    assert "x real time" in result.stdout and any(
        abs(float(x)) > 0.05
        for x in bends.strip(" []").replace("[", "").replace("]", "").split(",")
    )


def test_readme_is_a_front_door():
    lines = open(os.path.join(ROOT, "README.md")).read().splitlines()
    assert len(lines) <= 160
    for page in (
        "architecture",
        "components",
        "teleoperation",
        "delay_stability",
        "pcc",
        "kmf",
        "search",
        "reproduction",
        "errata",
        "estimator",
        "failure_behaviour",
    ):
        assert os.path.exists(
            os.path.join(ROOT, "docs", f"{page}.md")
        ) and f"docs/{page}.md" in "\n".join(lines)


@pytest.mark.slow
def test_swap_example_runs_and_both_plants_agree():
    block = code_block(os.path.join("docs", "components.md"), "swap-example")
    result = subprocess.run(
        [sys.executable, "-c", block], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr
    lines = dict(line.split(" ", 1) for line in result.stdout.strip().splitlines())
    assert set(lines) == {"pcc", "multibody"}
    pcc = [float(x) for x in lines["pcc"].strip("[] ").split()]
    mbp = [float(x) for x in lines["multibody"].strip("[] ").split()]
    assert max(abs(a - b) for a, b in zip(pcc, mbp)) < 1e-3 and max(map(abs, pcc)) > 0.01
