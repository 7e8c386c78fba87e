"""A person at the master through a browser (Meshcat): move each master section with the
sliders under "Open Controls"; master (left) and slave (right) are drawn live, the felt cable
forces as red bars on the master.

    python diagrams/browser_operator.py                      # experiment 3, 0.1 s delay, 120 s
    python diagrams/browser_operator.py --duration 600 --meshcat-port 7001 \\
        --summary out/browser.json

Prints the page's address on its first line and starts when a browser opens it. The distributed
master takes the same operator: ``continuum-drake master --operator browser``.
"""

import argparse
import json
import os
import sys

from continuum_drake.experiments.browser_operator import run_browser_teleoperation, start_meshcat
from continuum_drake.experiments.teleoperation import EXPERIMENTS
from continuum_drake.outputs import write_text_atomic


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--experiment", choices=EXPERIMENTS, default="unknown_obstacle")
    parser.add_argument("--delay", type=float, default=0.1, help="one-way delay [s]")
    parser.add_argument(
        "--duration",
        type=float,
        default=120.0,
        help="run length [s] from when a browser opens the page",
    )
    parser.add_argument(
        "--wait-timeout",
        type=float,
        default=300.0,
        help="how long to wait for a browser [s] (0: start at once)",
    )
    parser.add_argument(
        "--meshcat-port", type=int, help="Meshcat's port (default: the first free from 7000)"
    )
    parser.add_argument(
        "--summary", metavar="FILE.json", help="write the final state here (atomically)"
    )
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.delay < 0:
        parser.error("--duration must be > 0 and --delay >= 0")
    if args.summary and not os.path.isdir(os.path.dirname(os.path.abspath(args.summary))):
        parser.error(f"the directory of {args.summary!r} does not exist")
    meshcat = start_meshcat(args.meshcat_port)
    try:
        summary = run_browser_teleoperation(
            args.experiment,
            args.delay,
            args.duration,
            meshcat,
            ready=lambda url: print(url, flush=True),
            wait_timeout=args.wait_timeout,
        )
    except TimeoutError as error:
        print(f"browser_operator: {error}", file=sys.stderr)
        sys.exit(3)
    text = json.dumps(summary, indent=2)
    if args.summary:
        write_text_atomic(args.summary, text + "\n")
    print(text, file=sys.stderr)


if __name__ == "__main__":
    main()
