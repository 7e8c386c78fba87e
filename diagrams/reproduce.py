"""Run every diagrams/ script at full length, then write out/report/index.html (``make reproduce``).

Each run's output streams to the terminal prefixed with its name and is saved to
out/report/logs/<name>.log; an overall line shows which run of how many is going and the time
spent. A failed run is recorded and the others still run; the report then shows its claims as
"not run", and the command exits non-zero.

    python diagrams/reproduce.py [--out out] [--only search teleoperation ...]
    python diagrams/reproduce.py --executor processes:2         # two scripts at a time
    python diagrams/reproduce.py --executor tcp://host:8786     # on a Dask cluster (shared out/)

With ``--executor`` (``continuum_drake.executors.make_executor``) the scripts run as cases on
it, each writing its log file; a line reports each run as it finishes. On a Dask cluster the
workers need this checkout and ``--out`` at the same paths (a shared file system).
``--quick`` passes ``--quick`` to every script (a check run: the report gives no verdicts).
``--bag DIR`` passes ``--bag DIR/<name>`` to every script that simulates in time (all but
kinematics and search): a rosbag2 folder of each run (docs/data.md).
"""

import argparse
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

UNRECORDED = ("kinematics", "search")
"""The runs whose scripts simulate nothing in time (no ``--bag``)."""

RUNS = (  # (name, script, arguments); the output directory is appended per run
    ("kinematics", "kinematics_demo.py", ["--out", "{out}"]),
    ("pcc", "pcc_step_response.py", ["--out", "{out}/pcc"]),
    ("estimator", "estimator_validation.py", ["--out", "{out}/estimator"]),
    ("teleoperation", "teleoperation.py", ["all", "--out", "{out}/teleoperation"]),
    (
        "teleoperation_delay",
        "teleoperation.py",
        ["unknown_obstacle", "--delay", "0.1", "--out", "{out}/teleoperation"],
    ),
    ("delay_stability", "delay_stability.py", ["--out", "{out}/delay_stability"]),
    ("search", "search_study.py", ["--out", "{out}/search"]),
    ("kmf", "kmf_tracking.py", ["--out", "{out}/kmf"]),
    ("planning", "planning.py", ["--out", "{out}/planning"]),
    ("rod_theory", "rod_theory.py", ["--out", "{out}/rod_theory"]),
    ("channels", "channels.py", ["--out", "{out}/channels"]),
    ("mmt_stability", "mmt_stability.py", ["--out", "{out}/mmt_stability"]),
    ("estimation", "estimation.py", ["--out", "{out}/estimation"]),
    (
        "estimated_teleoperation",
        "estimated_teleoperation.py",
        ["--out", "{out}/estimated_teleoperation"],
    ),
    ("tendril", "tendril.py", ["--out", "{out}/tendril"]),
    ("model_based_control", "model_based_control.py", ["--out", "{out}/model_based_control"]),
    ("contact", "contact.py", ["--out", "{out}/contact"]),
)


def run_one(name, script, arguments, out, logs):
    command = [sys.executable, os.path.join(HERE, script)] + [a.format(out=out) for a in arguments]
    os.makedirs(logs, exist_ok=True)
    with open(os.path.join(logs, f"{name}.log"), "w") as log:
        process = subprocess.Popen(
            command,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        for line in process.stdout:
            log.write(line)
            log.flush()
            print(f"  [{name}] {line.rstrip()}", flush=True)
        return process.wait()


def run_on_executor(runs, out, logs, spec, start):
    """Run ``runs`` as cases of the executor ``spec``; returns the names of the failed runs."""
    from continuum_drake.executors import CaseFailure, make_executor
    from continuum_drake.experiments.scripting import run_script

    cases = [
        {
            "name": name,
            "command": [sys.executable, os.path.join(HERE, script)]
            + [a.format(out=out) for a in arguments],
            "cwd": ROOT,
            "log": os.path.abspath(os.path.join(logs, f"{name}.log")),
        }
        for name, script, arguments in runs
    ]
    print(f"=== {len(cases)} runs on {spec}", flush=True)

    def progress(done, total):
        print(
            f"=== {done}/{total} runs finished ({(time.perf_counter() - start) / 60:.1f} min)",
            flush=True,
        )

    executor = make_executor(spec)
    try:
        results = executor.map(run_script, cases, progress=progress)
    finally:
        executor.close()
    failed = []
    for case, result in zip(cases, results):
        if isinstance(result, CaseFailure):
            print(f"=== {case['name']}: FAILED to run ({result.error})", flush=True)
            failed.append(case["name"])
        elif result["returncode"] != 0:
            print(
                f"=== {case['name']}: FAILED (exit {result['returncode']}, see {result['log']})",
                flush=True,
            )
            failed.append(case["name"])
        else:
            print(f"=== {case['name']}: ok in {result['minutes']:.1f} min", flush=True)
    return failed


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out")
    parser.add_argument("--only", nargs="*", help=f"run names among {[r[0] for r in RUNS]}")
    parser.add_argument(
        "--executor",
        default="in-process",
        help="in-process (default, output streamed), processes:N or a Dask scheduler address",
    )
    parser.add_argument(
        "--quick", action="store_true", help="pass --quick to every script (no verdicts)"
    )
    parser.add_argument(
        "--bag", metavar="DIR", help="record every run's bags in DIR/<name>/ (docs/data.md)"
    )
    args = parser.parse_args(argv)
    names = [r[0] for r in RUNS]
    unknown = set(args.only or []) - set(names)
    if unknown:
        parser.error(f"--only: unknown run names {sorted(unknown)}; choose from {names}")
    runs = [r for r in RUNS if not args.only or r[0] in args.only]
    if args.quick:
        runs = [(name, script, arguments + ["--quick"]) for name, script, arguments in runs]
    if args.bag:
        runs = [
            (name, script, arguments)
            if name in UNRECORDED
            else (name, script, arguments + ["--bag", os.path.join(args.bag, name)])
            for name, script, arguments in runs
        ]
    logs = os.path.join(args.out, "report", "logs")
    start, failed = time.perf_counter(), []
    if args.executor != "in-process":
        failed = run_on_executor(runs, args.out, logs, args.executor, start)
        runs = []
    for k, (name, script, arguments) in enumerate(runs):
        elapsed = time.perf_counter() - start
        print(
            f"=== [{k + 1}/{len(runs)}] {name}: {script} (overall {elapsed / 60:.1f} min so far)",
            flush=True,
        )
        t0 = time.perf_counter()
        code = run_one(name, script, arguments, args.out, logs)
        status = "ok" if code == 0 else f"FAILED (exit {code}, see {logs}/{name}.log)"
        print(
            f"=== [{k + 1}/{len(runs)}] {name}: {status} in "
            f"{(time.perf_counter() - t0) / 60:.1f} min",
            flush=True,
        )
        if code != 0:
            failed.append(name)

    from continuum_drake.tools.report import build_report, evaluate

    path = build_report(args.out)
    rows = evaluate(args.out)
    holds = sum(1 for _, text, h, _ in rows if h is True)
    fails = sum(1 for _, text, h, _ in rows if h is False)
    missing = sum(1 for _, text, _, _ in rows if text.startswith("not run"))
    print(
        f"report: {path} ({holds} hold, {fails} do not, {missing} not run) after "
        f"{(time.perf_counter() - start) / 60:.1f} min"
    )
    if failed:
        print(f"failed runs: {failed}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
