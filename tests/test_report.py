"""The reproduction report: verdicts from the scripts' files, and the page in headless Chromium."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from continuum_drake.report import CLAIMS, build_report, evaluate

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    """An out/ tree with one real (quick) script run: the search study."""
    out = tmp_path_factory.mktemp("out")
    result = subprocess.run([sys.executable, os.path.join(ROOT, "diagrams", "search_study.py"), "--quick",
                             "--out", str(out / "search")], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    return out


def test_claims_read_their_numbers_or_say_not_run(out):
    rows = {claim.ref: (text, holds, figures) for claim, text, holds, figures in evaluate(str(out))}
    assert len(rows) == len(CLAIMS)
    text, holds, figures = rows["Table 4.1 / Fig. 4.2"]
    assert holds is True and "0.0" in text and figures
    text, holds, figures = rows["Fig. 2.9"]
    assert text.startswith("not run") and holds is None and not figures


def test_a_claim_that_fails_is_reported_as_failing(out, tmp_path):
    bad = tmp_path / "out"
    shutil.copytree(out, bad)
    results = json.loads((bad / "search" / "results.json").read_text())
    results["spatial"]["theta_mean"] = [1.0, 0.5, -3.0]  # theta_S below theta_I
    (bad / "search" / "results.json").write_text(json.dumps(results))
    rows = {claim.ref: holds for claim, _, holds, _ in evaluate(str(bad))}
    assert rows["Fig. 4.4"] is False


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed (make test installs it as root)")
def test_page_loads_in_headless_chromium_with_every_image_and_no_console_errors(out, tmp_path):
    page = build_report(str(out))
    result = subprocess.run(["chromium", "--headless=new", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr",
                             "--v=0", "--virtual-time-budget=5000", f"--user-data-dir={tmp_path / 'profile'}",
                             "--dump-dom", f"file://{os.path.abspath(page)}"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    dom = result.stdout
    assert "continuum_drake: reproduction of Frazelle (2021)" in dom
    images = dom.split('data-images="')[1].split('"')[0]
    loaded, total = map(int, images.split("/"))
    assert total == sum(len(figures) for *_, figures in evaluate(str(out))) >= 6 and loaded == total
    console = [line for line in result.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line]
    assert console == []
