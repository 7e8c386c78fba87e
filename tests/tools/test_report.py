"""The reproduction report: verdicts from the scripts' files, provenance (run.json), robustness to
partial out/ trees, and the page in headless Chromium."""

import json
import os
import re
import shutil
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import pytest

from continuum_drake.experiments import provenance
from continuum_drake.experiments.provenance import run_record, write_run_record
from continuum_drake.tools.report import CLAIMS, build_report, evaluate, main, read_run_record

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    """An out/ tree with one real (quick) script run: the search study."""
    out = tmp_path_factory.mktemp("out")
    result = subprocess.run(
        [
            sys.executable,
            os.path.join(ROOT, "diagrams", "search_study.py"),
            "--quick",
            "--out",
            str(out / "search"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    return out


@pytest.mark.slow
def test_claims_read_their_numbers_or_say_not_run(out):
    rows = {row.claim.ref: row for row in evaluate(str(out))}
    assert len(rows) == len(CLAIMS)
    row = rows["Table 4.1 / Fig. 4.2"]
    # The numbers satisfy the claim, but a quick run (or one without run.json) gets no verdict.
    assert row.measured is True and "0.0" in row.text and row.figures
    assert row.status in ("quick", "unknown") and row.holds is None
    text, holds, figures = rows["Fig. 2.9"].text, rows["Fig. 2.9"].holds, rows["Fig. 2.9"].figures
    assert text.startswith("not run") and holds is None and not figures


@pytest.mark.slow
def test_a_claim_that_fails_is_reported_as_failing(out, tmp_path):
    bad = tmp_path / "out"
    shutil.copytree(out, bad)
    results = json.loads((bad / "search" / "results.json").read_text())
    results["spatial"]["theta_mean"] = [1.0, 0.5, -3.0]  # theta_S below theta_I
    (bad / "search" / "results.json").write_text(json.dumps(results))
    write_run_record(str(bad / "search"), quick=False, argv=[])  # as if a full run had written it
    rows = {claim.ref: holds for claim, _, holds, _ in evaluate(str(bad))}
    assert rows["Fig. 4.4"] is False and rows["Table 4.1 / Fig. 4.2"] is True


# ----- fast tests: hand-written out/ trees, no script runs -------------------------------------
def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def _passing_teleoperation(out):
    """Summaries with which Figs. 2.9-2.11 hold."""
    t = out / "teleoperation"
    _write(
        t / "max_length_summary.json",
        json.dumps({"final_distal_forces_N": [4.0, 4.2, 4.1], "min_force_when_5mm_beyond_N": 3.5}),
    )
    _write(
        t / "known_obstacle_summary.json",
        json.dumps(
            {"force_while_u_nonpositive_N": 0.01, "cable1_max_N": 0.02, "cable3_max_N": 0.0}
        ),
    )
    _write(
        t / "unknown_obstacle_delay100ms_summary.json",
        json.dumps({"obstacle_direction_error_deg": 5.0, "contact_force_fraction": 0.8}),
    )


def _verdict_cell(page, ref):
    return re.search(
        rf"<td>{re.escape(ref)}</td><td>.*?</td><td>.*?</td>"
        r"<td class=\"(\w+)\">(.*?)</td><td>(.*?)</td>",
        page,
    ).groups()


def test_claims_live_in_one_out_subdirectory_each():
    for claim in CLAIMS:
        assert {f.split("/")[0] for f in claim.figures} == {claim.source}
    assert {c.source for c in CLAIMS} == {
        "teleoperation",
        "pcc",
        "estimator",
        "delay_stability",
        "kmf",
        "search",
        "rod_theory",
    }


def test_report_builds_from_an_empty_out_dir_with_every_row_not_run(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    page = Path(build_report(str(out))).read_text()
    rows = evaluate(str(out))
    assert len(rows) == len(CLAIMS)
    assert all(
        r.status == "not run" and r.holds is None and r.text.startswith("not run") and not r.figures
        for r in rows
    )
    assert "0 claims hold, 0 do not, 0 have no verdict" in page and f"{len(CLAIMS)} not run" in page
    assert "holds</td>" not in page
    main(["--out", str(out)])  # python -m continuum_drake.tools.report
    assert "wrote" in capsys.readouterr().out


def test_partial_and_truncated_results_are_not_run_instead_of_a_crash(tmp_path, capsys):
    out = tmp_path / "out"
    # What delay_stability.py --quick writes: no "validation", no "wave" (the KeyError).
    _write(
        out / "delay_stability" / "results.json",
        json.dumps(
            {
                "delays_s": [0.0, 0.1],
                "C_e_N_per_m": [100.0, 3000.0],
                "largest_stable_C_e_at_0.1s": 800.0,
                "max_length_at_that_C_e": None,
                "autodiff_check": {"max_relative_mismatch": 1e-12, "ticks": 10},
                "wall_time_s": 1.0,
            }
        ),
    )
    write_run_record(str(out / "delay_stability"), quick=True, argv=["--quick"])
    _write(
        out / "search" / "results.json", '{"planar": {"into_goal_probability": {"a": 0.9'
    )  # truncated
    _write(out / "kmf" / "results.csv", "mapping,path\n3dof,line\n")  # columns missing
    _write(out / "pcc" / "exp1_steady_state.csv", "joint,q_final_rad\nu1,-0.1\n")  # joints missing
    _write(out / "estimator" / "errors.csv", "method,category,case\n")  # no rows
    _write(
        out / "teleoperation" / "max_length_summary.json", json.dumps({"final_distal_forces_N": []})
    )
    page = Path(build_report(str(out))).read_text()
    rows = {row.claim.ref: row for row in evaluate(str(out))}
    for ref in (
        "Delay stability",
        "Wave channel",
        "Table 4.1 / Fig. 4.2",
        "Fig. 4.4",
        "Fig. 4.9",
        "Leak fault",
        "Fig. 3.8 / Table 3.2 exp. 1",
        "Figs. 3.6-3.7",
        "Fig. 2.9",
    ):
        assert rows[ref].text.startswith("not run (incomplete: "), (ref, rows[ref].text)
        assert rows[ref].holds is None and rows[ref].status == "not run"
    assert "no 'validation' in delay_stability/" in rows["Delay stability"].text
    assert rows["Delay stability"].run_text.startswith("quick run, ")
    assert _verdict_cell(page, "Delay stability")[:2] == ("na", "not run")
    assert "holds</td>" not in page
    main(["--out", str(out)])
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize(
    "quick, label",
    [(True, "quick run: no verdict"), (False, "holds"), (None, "unknown provenance: no verdict")],
)
def test_only_a_full_run_is_marked_holding(tmp_path, quick, label):
    out = tmp_path / "out"
    _passing_teleoperation(out)
    if quick is not None:
        write_run_record(str(out / "teleoperation"), quick=quick, argv=["--quick"] if quick else [])
    rows = {row.claim.ref: row for row in evaluate(str(out))}
    page = Path(build_report(str(out))).read_text()
    for ref in ("Fig. 2.9", "Fig. 2.10", "Fig. 2.11"):
        row = rows[ref]
        assert row.measured is True and not row.text.startswith("not run")
        assert row.holds is (True if quick is False else None)
        css, shown, run = _verdict_cell(page, ref)
        assert shown == label and (css == "ok") == (quick is False)
        assert run.startswith(
            {True: "quick run, ", False: "full run, ", None: "provenance unknown"}[quick]
        )
    assert f"{3 if quick is False else 0} claims hold" in page
    assert f"{0 if quick is False else 3} have no verdict" in page


def test_an_unreadable_run_json_is_unknown_provenance(tmp_path):
    out = tmp_path / "out"
    _passing_teleoperation(out)
    for text in ('{"quick": false', '{"quick": "no"}', "[]"):
        _write(out / "teleoperation" / "run.json", text)
        row = {row.claim.ref: row for row in evaluate(str(out))}["Fig. 2.9"]
        assert (
            row.status == "unknown"
            and row.holds is None
            and row.run_text == "provenance unknown (run.json unreadable)"
        )


def test_run_record_says_quick_or_full_date_commit_and_arguments(tmp_path):
    record = run_record(1, ["--quick", "--out", "out/pcc"], {"seeds": 1})
    assert (
        record["quick"] is True
        and record["argv"] == ["--quick", "--out", "out/pcc"]
        and record["config"] == {"seeds": 1}
    )
    datetime.strptime(record["date"], "%Y-%m-%dT%H:%M:%SZ")
    assert re.fullmatch(r"[0-9a-f]{4,40}(-dirty)?|unknown", record["commit"])
    if (
        shutil.which("git")
        and subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, check=False
        ).returncode
        == 0
    ):
        assert record["commit"] != "unknown"
    assert run_record(False)["argv"] == sys.argv[1:] and run_record(False)["config"] is None
    path = write_run_record(str(tmp_path / "pcc"), False, ["--out", "x"], {"n": 13})
    assert path == str(tmp_path / "pcc" / "run.json") and os.listdir(tmp_path / "pcc") == [
        "run.json"
    ]
    written = read_run_record(str(tmp_path / "pcc"))
    assert (
        written["quick"] is False
        and written["argv"] == ["--out", "x"]
        and written["config"] == {"n": 13}
    )
    assert read_run_record(str(tmp_path / "missing")) is None


def test_commit_is_unknown_when_git_is_unavailable(monkeypatch):
    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")

    monkeypatch.setattr(provenance.subprocess, "run", no_git)
    assert provenance.commit() == "unknown" and run_record(True)["commit"] == "unknown"


@pytest.mark.skipif(
    shutil.which("chromium") is None,
    reason="Debian's chromium is not installed (make test installs it as root)",
)
@pytest.mark.slow
def test_page_loads_in_headless_chromium_with_every_image_and_no_console_errors(out, tmp_path):
    page = build_report(str(out))
    result = subprocess.run(
        [
            "chromium",
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=5000",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--dump-dom",
            f"file://{os.path.abspath(page)}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    dom = result.stdout
    assert "continuum_drake: reproduction of Frazelle (2021)" in dom
    images = dom.split('data-images="')[1].split('"')[0]
    loaded, total = map(int, images.split("/"))
    assert total == sum(len(figures) for *_, figures in evaluate(str(out))) >= 6 and loaded == total
    console = [
        line for line in result.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line
    ]
    assert console == []
