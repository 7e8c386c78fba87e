"""Load a ``diagrams/`` script as a module, so tests call its ``main([...])`` in-process."""

import importlib.util
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load_script(name):
    """The module of ``diagrams/<name>.py``."""
    spec = importlib.util.spec_from_file_location(
        f"diagrams_{name}", os.path.join(ROOT, "diagrams", f"{name}.py")
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def assert_report_builds(out_root, read=True):
    """The reproduction report builds from ``out_root`` (whatever it holds) and gives no row a
    verdict unless that row's results come from a full run; with ``read``, some row reads the
    quick run's results."""
    from continuum_drake.tools.report import build_report, evaluate

    rows = evaluate(str(out_root))
    build_report(str(out_root))
    assert (out_root / "report" / "index.html").exists()
    assert not read or any(
        row.status == "quick" for row in rows
    )  # the quick run's rows are read ...
    for row in rows:
        assert row.status != "quick" or row.holds is None, (
            row.claim.ref,
            row.run_text,
        )  # ... without a verdict
    return rows


def start_teleoperation(tmp_path, *options):
    """``diagrams/teleoperation.py unknown_obstacle`` for 60 s with ``options`` in its own
    process (no replay or block diagram; results under tmp_path/out, stderr in
    tmp_path/stderr.txt: a file, as a pipe left undrained can block the child)."""
    import subprocess
    import sys

    return subprocess.Popen(
        [
            sys.executable,
            os.path.join(ROOT, "diagrams", "teleoperation.py"),
            "unknown_obstacle",
            "--duration",
            "60",
            *options,
            "--no-html",
            "--svg",
            "",
            "--out",
            str(tmp_path / "out"),
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=open(tmp_path / "stderr.txt", "wb"),
    )
