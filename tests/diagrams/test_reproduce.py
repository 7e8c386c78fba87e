"""``make reproduce`` on an executor: scripts run as cases on two local worker processes give the
same results directory as one after another in process; a failing run is reported and counted."""

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
RUNS = ["kinematics", "pcc"]


def reproduce(out, *options):
    return subprocess.run(
        [
            sys.executable,
            os.path.join(ROOT, "diagrams", "reproduce.py"),
            "--only",
            *RUNS,
            "--quick",
            "--out",
            str(out),
            *options,
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )


def files(root):
    return sorted(
        os.path.relpath(os.path.join(d, f), root) for d, _, names in os.walk(root) for f in names
    )


def test_reproduce_on_two_worker_processes_matches_in_process(tmp_path):
    parallel = reproduce(tmp_path / "parallel", "--executor", "processes:2")
    assert parallel.returncode == 0, parallel.stdout[-2000:] + parallel.stderr[-2000:]
    assert "=== 2/2 runs finished" in parallel.stdout and "=== pcc: ok" in parallel.stdout
    serial = reproduce(tmp_path / "serial")
    assert serial.returncode == 0
    assert files(tmp_path / "parallel") == files(tmp_path / "serial")
    for name in RUNS:
        assert (tmp_path / "parallel" / "report" / "logs" / f"{name}.log").stat().st_size > 0


def test_a_failing_run_on_an_executor_is_reported_and_fails_the_command(tmp_path):
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("")
    result = reproduce(blocker / "out", "--executor", "processes:2")
    assert result.returncode != 0
    assert "FAILED" in result.stdout or "FAILED" in result.stderr
