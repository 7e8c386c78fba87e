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

from continuum_drake.config_io import load_config, save_config
from continuum_drake.experiments.browser_operator import (
    BrowserOperatorConfig,
    run_browser_teleoperation,
    start_meshcat,
)
from continuum_drake.experiments.scripting import add_bag_argument, records_runs
from continuum_drake.experiments.teleoperation import EXPERIMENTS
from continuum_drake.outputs import write_text_atomic


@records_runs
def main(argv: list[str] | None = None) -> None:
    defaults = BrowserOperatorConfig()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--experiment", choices=EXPERIMENTS, default=defaults.experiment)
    parser.add_argument("--delay", type=float, default=defaults.delay, help="one-way delay [s]")
    parser.add_argument(
        "--duration",
        type=float,
        default=defaults.duration,
        help="run length [s] from when a browser opens the page",
    )
    parser.add_argument(
        "--wait-timeout",
        type=float,
        default=defaults.wait_timeout,
        help="how long to wait for a browser [s] (0: start at once)",
    )
    parser.add_argument(
        "--meshcat-port",
        type=int,
        default=defaults.meshcat_port,
        help="Meshcat's port (default 0: the first free from 7000)",
    )
    parser.add_argument(
        "--summary", metavar="FILE.json", help="write the final state here (atomically)"
    )
    parser.add_argument(
        "--config",
        metavar="FILE.yaml",
        help="the settings from a YAML file (write one with --print-config); overrides the options",
    )
    parser.add_argument(
        "--print-config", action="store_true", help="print the settings as YAML and exit"
    )
    add_bag_argument(parser)
    args = parser.parse_args(argv)
    try:
        if args.config:
            settings = load_config(BrowserOperatorConfig, filename=args.config)
        else:
            settings = BrowserOperatorConfig(
                args.experiment, args.delay, args.duration, args.wait_timeout, args.meshcat_port
            )
    except ValueError as error:
        parser.error(str(error))
    if args.print_config:
        sys.stdout.write(save_config(settings))
        return
    if args.summary and not os.path.isdir(os.path.dirname(os.path.abspath(args.summary))):
        parser.error(f"the directory of {args.summary!r} does not exist")
    meshcat = start_meshcat(settings.meshcat_port or None)
    try:
        summary = run_browser_teleoperation(
            settings.experiment,
            settings.delay,
            settings.duration,
            meshcat,
            ready=lambda url: print(url, flush=True),
            wait_timeout=settings.wait_timeout,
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
