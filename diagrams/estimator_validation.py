"""Validation of the minimum-energy curvature estimator (Ch. 3.3, after Figs. 3.6-3.7).

The simulated hanging OctArm of Table 3.1 is the ground truth (the dissertation used three IMUs
per section): static cases at equilibrium under constant torques, and experiment 7 of Table 3.2
during motion (``continuum_drake.experiments.estimator_validation``, settings
``EstimatorValidation``). Writes under out/estimator/: errors.csv, errors.png, dynamic.png,
run.json, and prints a summary.

    python diagrams/estimator_validation.py [--out out/estimator] [--quick] [--config FILE.yaml]
        [--print-config]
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

from continuum_drake.estimator import METHODS  # noqa: E402
from continuum_drake.experiments.estimator_validation import (  # noqa: E402
    DYNAMIC_CASE,
    EstimatorValidation,
    run_estimator_validation,
)
from continuum_drake.experiments.pcc_steps import STEP_TIME  # noqa: E402
from continuum_drake.experiments.scripting import (
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.simulation import ProgressPrinter  # noqa: E402


def errors_csv(rows):
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.3e}" if isinstance(v, float) else v) for k, v in row.items()})
    return buffer.getvalue()


def plot_errors(run, path):
    names = run.static_case_names
    fig, ax = plt.subplots(figsize=(10, 4.4))
    width = 0.38
    for m_index, method in enumerate(METHODS):
        worst = [run.worst_error(name, method) for name in names]
        ax.bar(
            np.arange(len(names)) + (m_index - 0.5) * width,
            np.maximum(worst, 1e-16),
            width,
            label=method,
        )
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(names)))
    ax.set_xticklabels(names, rotation=30, ha="right", fontsize=8)
    ax.set_xlabel("static case (constant joint torques)")
    ax.set_ylabel("worst mid/tip orientation error [rad]")
    ax.set_title("Minimum-energy estimate vs. simulated equilibrium (hanging OctArm, Table 3.1)")
    ax.legend(title="estimator method")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_dynamic(run, path):
    fig, ax = plt.subplots(figsize=(8, 3.4))
    for method in METHODS:
        ax.semilogy(run.times, np.maximum(run.dynamic[method], 1e-16), label=method)
    ax.axvline(STEP_TIME, color="0.7", lw=0.8, label=f"torque step ({STEP_TIME:g} s)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("worst orientation error [rad]")
    ax.set_title("Experiment 7: the static estimator during motion")
    ax.legend(title="estimator method")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "estimator"))
    args = parser.parse_args(argv)
    try:
        settings = settings_from(args, EstimatorValidation, EstimatorValidation.quick_study)
    except ValueError as error:
        parser.error(str(error))

    run = run_estimator_validation(
        settings,
        progress=lambda m: print(m, file=sys.stderr, flush=True),
        simulation_progress=ProgressPrinter,
    )
    os.makedirs(args.out, exist_ok=True)
    write_text_atomic(os.path.join(args.out, "errors.csv"), errors_csv(run.rows))
    plot_errors(run, os.path.join(args.out, "errors.png"))
    plot_dynamic(run, os.path.join(args.out, "dynamic.png"))
    finish_run(args.out, settings.quick, argv if argv is not None else sys.argv[1:], settings)

    print(
        f"{'category':<24} {'case':<32} {'method':<11} {'worst error [rad]':>17} "
        f"{'estimate [us]':>13}"
    )
    for category, name, method, worst, micros in run.summary():
        micros_text = "-" if name == DYNAMIC_CASE else f"{micros:.0f}"
        print(f"{category:<24} {name:<32} {method:<11} {worst:17.2e} {micros_text:>13}")
    print(f"wrote {args.out}/errors.csv, errors.png, dynamic.png")


if __name__ == "__main__":
    main()
