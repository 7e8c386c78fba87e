"""Provenance of a results directory: ``<out_dir>/run.json`` says whether the run was quick or full,
when it ran, from which commit and with which arguments.

Each ``diagrams/`` script writes it next to its results (``write_run_record(args.out, args.quick,
argv)``); ``continuum_drake.tools.report`` reads it (``report.read_run_record``, so the library
never imports this package) and gives no verdict on a quick run or on results without a valid
``run.json``.
"""

import json
import os
import subprocess
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any, Optional

from continuum_drake.outputs import write_text_atomic

RUN_RECORD = "run.json"


def _git(*args):
    """stdout of ``git <args>`` in this file's repository, or None when git or the repository
    fails."""
    try:
        result = subprocess.run(
            ["git", *args],
            cwd=os.path.dirname(os.path.abspath(__file__)),
            check=False,
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (
        OSError,
        subprocess.SubprocessError,
        ValueError,
    ):  # no git, no directory, timeout: "unknown"
        return None
    return result.stdout if result.returncode == 0 else None


def commit() -> str:
    """``git rev-parse --short HEAD`` of this file's repository, "-dirty" appended when tracked
    files have changes; "unknown" when git or the repository is unavailable. Never raises."""
    head = _git("rev-parse", "--short", "HEAD")
    if not head or not head.strip():
        return "unknown"
    status = _git("status", "--porcelain", "--untracked-files=no")
    if status is None:
        return "unknown"
    return head.strip() + ("-dirty" if status.strip() else "")


def run_record(
    quick: bool, argv: Optional[Sequence[str]] = None, config: Any = None
) -> dict[str, Any]:
    """The provenance dict: ``quick`` (bool), ``date`` (UTC, ISO 8601 to the second), ``commit``,
    ``argv`` (the script's arguments; ``sys.argv[1:]`` when None, as argparse reads them) and
    ``config`` (any JSON-able object, or None)."""
    return {
        "quick": bool(quick),
        "date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "commit": commit(),
        "argv": [str(a) for a in (sys.argv[1:] if argv is None else argv)],
        "config": config,
    }


def write_run_record(
    out_dir: str, quick: bool, argv: Optional[Sequence[str]] = None, config: Any = None
) -> str:
    """Write ``run_record(quick, argv, config)`` to ``<out_dir>/run.json`` atomically; return its
    path."""
    path = os.path.join(out_dir, RUN_RECORD)
    write_text_atomic(path, json.dumps(run_record(quick, argv, config), indent=2) + "\n")
    return path
