"""What every ``diagrams/`` script shares: ``--config FILE.yaml``, ``--print-config``, ``--quick``,
``--out`` and ``--bag DIR`` (``add_run_arguments``; ``records_runs`` makes ``--bag`` record every
run the script simulates), the settings they select (``settings_from``) and the results
directory's provenance (``finish_run``: ``run.json``); and ``run_script``, one script as a case of
an executor (``diagrams/reproduce.py --executor``)."""

import argparse
import contextlib
import functools
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, Optional, TypeVar

from continuum_drake.config_io import load_config, save_config
from continuum_drake.data.run_recording import recording_runs
from continuum_drake.experiments.provenance import write_run_record

_Settings = TypeVar("_Settings")


def add_run_arguments(parser: argparse.ArgumentParser, out_default: str, bag: bool = True) -> None:
    """Add the common options to an ``argparse`` parser (``--bag`` unless ``bag`` is False: a
    script that simulates nothing in time)."""
    parser.add_argument(
        "--config",
        metavar="FILE.yaml",
        help="the run's settings from a YAML file (write one with --print-config)",
    )
    parser.add_argument(
        "--print-config", action="store_true", help="print the settings as YAML and exit"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a short check run (marked quick: the report gives it no verdict)",
    )
    parser.add_argument(
        "--out", default=out_default, help=f"results directory (default {out_default})"
    )
    if bag:
        add_bag_argument(parser)


def add_bag_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--bag DIR`` (read by ``records_runs``) to an ``argparse`` parser. The parser's
    options can then no longer be abbreviated (``--ba`` would escape ``records_runs``)."""
    parser.add_argument(
        "--bag",
        metavar="DIR",
        help="record every simulated run as a rosbag2 folder (MCAP) DIR/<run> (docs/data.md)",
    )
    parser.allow_abbrev = False  # records_runs reads --bag spelled out


def records_runs(main: Callable[..., Any]) -> Callable[..., Any]:
    """Decorate a script's ``main(argv=None)``: with ``--bag DIR`` among the arguments, the
    whole of ``main`` runs inside ``data.run_recording.recording_runs(DIR)``, so every run its
    experiments build records a bag in DIR/<run>."""

    @functools.wraps(main)
    def recorded(argv: Optional[Sequence[str]] = None) -> Any:
        bag = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
        bag.add_argument("--bag")
        known, _ = bag.parse_known_args(sys.argv[1:] if argv is None else list(argv))
        with contextlib.ExitStack() as stack:
            try:
                stack.enter_context(recording_runs(known.bag))
            except ValueError as error:  # a usage error, as argparse reports one
                print(f"{os.path.basename(sys.argv[0])}: error: --bag: {error}", file=sys.stderr)
                raise SystemExit(2) from None
            return main(argv)

    return recorded


def settings_from(
    args: argparse.Namespace,
    schema: type[_Settings],
    quick: Optional[Callable[[], _Settings]] = None,
) -> _Settings:
    """The settings ``args`` select: ``--config`` loaded into ``schema`` (validated), else
    ``quick()`` with ``--quick``, else ``schema()``. With ``--print-config`` the YAML is printed
    and the process exits (status 0), as ``argparse``'s ``--help`` does."""
    if args.config:
        settings = load_config(schema, filename=args.config)
        if args.quick and hasattr(settings, "quick"):
            settings.quick = True
    elif args.quick and quick is not None:
        settings = quick()
    else:
        settings = schema()
    if args.print_config:
        sys.stdout.write(save_config(settings))
        raise SystemExit(0)
    return settings


def finish_run(
    out_dir: str, quick: bool, argv: Optional[Sequence[str]], settings: Optional[object] = None
) -> str:
    """Record the run's provenance in ``<out_dir>/run.json`` (quick or full, date, commit,
    arguments and the settings as YAML text); returns its path."""
    return write_run_record(
        out_dir, quick, argv, None if settings is None else save_config(settings)
    )


def run_script(case: dict[str, Any]) -> dict[str, Any]:
    """Run one ``diagrams/`` script as a case of an executor (``make reproduce --executor``):
    ``case`` is {"name", "command" (argument list), "cwd", "log" (path)}; its output goes to
    the log file. Returns {"name", "returncode", "minutes", "log"}: a script that fails is a
    result (its exit status), not an exception, so the other runs go on."""
    os.makedirs(os.path.dirname(os.path.abspath(case["log"])), exist_ok=True)
    start = time.perf_counter()
    with open(case["log"], "w") as log:
        code = subprocess.call(
            case["command"], cwd=case["cwd"], stdout=log, stderr=subprocess.STDOUT
        )
    return {
        "name": case["name"],
        "returncode": code,
        "minutes": (time.perf_counter() - start) / 60,
        "log": case["log"],
    }
