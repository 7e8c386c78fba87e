"""Profile any ``diagrams/`` run (``make profile EXPERIMENT="pcc_step_response.py --quick"``):
the script runs in this process under pyinstrument's sampling profiler and leaves, in ``--out``:

- ``<script>.html``: pyinstrument's interactive view (call tree and timeline: the flame graph);
- ``<script>.txt``: the call tree as text;
- ``<script>_functions.md``: where the time goes, one row per function or method (a
  ``LeafSystem``'s methods are named by their system's class): self time, its share, and the
  total time under it.

    python -m continuum_drake.tools.profile [--out DIR] [--interval S] SCRIPT [ARGS ...]

docs/performance.md shows these tables for the benchmarks."""

import argparse
import os
import runpy
import sys
from collections import defaultdict
from typing import Any, Optional

from continuum_drake.outputs import write_text_atomic

TOP_ROWS = 30
"""Rows of the functions table."""


def _rows(root: Any) -> tuple[list[tuple[str, float, float]], float]:
    """([(name, self time [s], total time [s])] by self time, whole run [s]) of a pyinstrument
    frame tree. A function's total counts each call path once (recursion is not doubled)."""
    own, total = defaultdict(float), defaultdict(float)

    def name_of(frame):
        where = os.path.basename(frame.file_path or "") or "?"
        owner = f"{frame.class_name}." if frame.class_name else ""
        return f"{owner}{frame.function} ({where})"

    def visit(frame, active):
        name = name_of(frame)
        real = [child for child in frame.children if not child.is_synthetic]
        own[name] += frame.time - sum(child.time for child in real)  # "[self]" leaves included
        if name not in active:
            total[name] += frame.time
        for child in real:
            visit(child, active | {name})

    visit(root, frozenset())
    rows = sorted(((n, own[n], total[n]) for n in own), key=lambda r: -r[1])
    return rows, root.time


def functions_table(root: Any, top: int = TOP_ROWS) -> str:
    """The Markdown table of ``_rows``: the ``top`` functions by self time."""
    rows, whole = _rows(root)
    lines = [
        "| function (file) | self [s] | self share | total [s] |",
        "|---|---|---|---|",
    ]
    for name, self_time, total in rows[:top]:
        share = self_time / whole if whole > 0 else 0.0
        lines.append(f"| `{name}` | {self_time:.3f} | {100 * share:.1f} % | {total:.3f} |")
    return "\n".join(lines) + "\n"


def profile_script(script: str, arguments: list[str], out: str, interval: float = 0.001) -> dict:
    """Run ``script`` (a path) with ``arguments`` as ``__main__`` under pyinstrument, sampling
    every ``interval`` [s]; write the three files in ``out``. Returns {"html", "text",
    "functions", "seconds", "exit"}: the paths, the profiled wall time [s] and the script's exit
    status (a script that exits non-zero is still profiled)."""
    from pyinstrument import Profiler
    from pyinstrument.renderers import ConsoleRenderer, HTMLRenderer

    if not os.path.isfile(script):
        raise ValueError(f"script {script!r} is not a file")
    if not interval > 0:
        raise ValueError(f"interval must be > 0 [s], got {interval!r}")
    name = os.path.splitext(os.path.basename(script))[0]
    os.makedirs(out, exist_ok=True)
    argv, status = sys.argv, 0
    profiler = Profiler(interval=interval)
    sys.argv = [script, *arguments]
    profiler.start()
    raised = None
    try:
        runpy.run_path(script, run_name="__main__")
    except SystemExit as exit_:
        status = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
    except Exception as error:  # profiled up to the error, which is raised after the files
        raised = error
    finally:
        profiler.stop()
        sys.argv = argv
    session = profiler.last_session
    paths = {
        "html": os.path.join(out, f"{name}.html"),
        "text": os.path.join(out, f"{name}.txt"),
        "functions": os.path.join(out, f"{name}_functions.md"),
    }
    write_text_atomic(paths["html"], HTMLRenderer().render(session))
    write_text_atomic(
        paths["text"], ConsoleRenderer(unicode=True, color=False, show_all=False).render(session)
    )
    root = session.root_frame()
    command = " ".join([script, *arguments])
    header = f"# Profile of `{command}`\n\n{session.duration:.2f} s wall.\n\n"
    write_text_atomic(paths["functions"], header + functions_table(root))
    if raised is not None:
        raise raised
    return {**paths, "seconds": session.duration, "exit": status}


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join("out", "profile"), help="output folder")
    parser.add_argument("--interval", type=float, default=0.001, help="sampling interval [s]")
    parser.add_argument("script", help="a diagrams/ script")
    parser.add_argument("arguments", nargs=argparse.REMAINDER, help="the script's arguments")
    args = parser.parse_args(argv)
    try:
        written = profile_script(args.script, args.arguments, args.out, args.interval)
    except ValueError as error:
        parser.error(str(error))
    print(f"profile: {written['html']} ({written['seconds']:.1f} s), {written['functions']}")
    return written["exit"]


if __name__ == "__main__":
    sys.exit(main())
