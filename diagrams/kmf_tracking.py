"""KMF tracking on the OctArm (4.2.5, Figs. 4.9-4.13): mappings x paths x seeds, leak fault.

    python diagrams/kmf_tracking.py [--quick] [--config FILE.yaml] [--out out/kmf] [--seeds N]
        [--executor in-process | processes:N | tcp://scheduler:8786]

Writes out/kmf/<mapping>_<path>.png (path with the 2 cm regions and the tip, tip over time),
results.csv (goals reached, time after the first goal, explorations, error at the goals, per
run), results.md (mean and spread over seeds) and run.json; prints the table. The study's cases,
seeds and durations are ``continuum_drake.experiments.kmf_tracking.KmfStudy`` (``--print-config``).
"""

import argparse
import csv
import io
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.executors import make_executor  # noqa: E402
from continuum_drake.experiments.kmf_tracking import KmfStudy, run_kmf_study, summary_table  # noqa: E402
from continuum_drake.experiments.scripting import (
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402


def plot_run(run, path):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    g = run.goals
    seen = np.all(np.isfinite(run.tip), axis=1)
    axes[0].plot(run.tip[seen, 0], run.tip[seen, 1], "-", lw=0.8, color="tab:blue", label="tip")
    for p in g:
        axes[0].add_patch(plt.Circle((p[0], p[1]), 0.02, color="tab:green", alpha=0.2))
    axes[0].plot(g[:, 0], g[:, 1], "k.", label="goals")
    axes[0].set_aspect("equal")
    axes[0].set_xlabel("camera x [m]")
    axes[0].set_ylabel("camera y [m]")
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=8)
    for k, name in enumerate("xyz"):
        axes[1].plot(run.times, run.tip[:, k], label=name)
    axes[1].step(
        run.times, run.goal_index / len(g) * 0.2 - 0.9, label="goal index (scaled)", color="0.5"
    )
    axes[1].set_xlabel("time [s]")
    axes[1].set_ylabel("tip (camera frame) [m]")
    axes[1].legend(fontsize=8)
    s = run.summary
    after = "-" if s["time_after_first_goal_s"] is None else f"{s['time_after_first_goal_s']:.0f}"
    fig.suptitle(
        f"KMF {run.mapping}: {s['goals_reached']}/{s['goals']} goals, "
        f"{after} s after the first, {s['explorations']} explorations"
    )
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "kmf"))
    parser.add_argument(
        "--seeds", type=int, default=None, help="seeds per case (default: the study's, 5)"
    )
    parser.add_argument(
        "--executor",
        default="in-process",
        help="where the runs go: in-process, processes[:N] (local workers) or a Dask scheduler "
        "address such as tcp://host:8786 (default in-process)",
    )
    args = parser.parse_args(argv)
    study = settings_from(args, KmfStudy, KmfStudy.quick_study)
    if args.seeds is not None:
        if args.seeds < 1:
            parser.error("--seeds must be >= 1")
        study.seeds = args.seeds
    try:
        executor = make_executor(args.executor)
    except (ValueError, OSError) as error:
        parser.error(f"--executor: {error}")
    total = len(list(study.configs()))
    print(f"{total} KMF runs on {executor.name}", file=sys.stderr, flush=True)
    try:
        rows, runs, failed = run_kmf_study(
            study,
            executor,
            progress=lambda done, total: print(
                f"  {done}/{total} runs finished", file=sys.stderr, flush=True
            ),
        )
    finally:
        executor.close()
    for failure in failed:
        case, seed, _ = failure.case
        print(f"failed: {case.label} seed {seed}: {failure.error}", file=sys.stderr)
    if not rows:
        raise SystemExit("every KMF run failed")
    os.makedirs(args.out, exist_ok=True)
    for row, run in zip(rows, runs):
        if row["seed"] == 0:
            plot_run(
                run,
                os.path.join(
                    args.out,
                    f"{row['mapping']}_{row['path']}{'_leak' if row['leak_Pa'] else ''}.png",
                ),
            )
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(os.path.join(args.out, "results.csv"), buffer.getvalue())
    table = summary_table(rows)
    write_text_atomic(os.path.join(args.out, "results.md"), table)
    finish_run(args.out, study.quick, argv if argv is not None else sys.argv[1:], study)
    print(table, end="")
    print(f"wrote {args.out}/results.csv, results.md, run.json and figures")
    if failed:
        raise SystemExit(
            f"{len(failed)} of {total} KMF runs failed (listed above); the tables hold the others"
        )


if __name__ == "__main__":
    main()
