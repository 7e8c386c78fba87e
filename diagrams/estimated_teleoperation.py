"""Experiment 3 of 2.2.9 with the slave sensed as the hardware is, beside ground truth
(docs/estimation.md).

The settings are ``continuum_drake.experiments.estimated_teleoperation.EstimatedTeleopStudy``:
the direct channel at 0.1 s and model-mediated teleoperation at 2 s one-way delay, each with
``sensing: ground_truth`` and ``sensing: estimated`` (the slave controller on the state
estimator's muscle lengths, the environment estimator on the contact estimator's force).
Writes <out>/summary.json (direction error, contact fraction, felt force, the estimates'
errors), <out>/comparison.png, <out>/contact_estimate.png and <out>/run.json.

    python diagrams/estimated_teleoperation.py [--out out/estimated_teleoperation]
                                               [--config FILE.yaml] [--print-config] [--quick]
"""

import argparse
import json
import os
import sys
from typing import Optional

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.experiments.estimated_teleoperation import (  # noqa: E402
    EstimatedTeleopStudy,
    run_study,
    section_moment,
)
from continuum_drake.experiments.scripting import (
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402

COLUMNS = (
    ("obstacle_direction_error_deg", "obstacle direction error [deg]"),
    ("contact_force_fraction", "felt force delivered in contact [fraction]"),
    ("felt_contact_force_N", "largest felt cable force in contact [N]"),
)


def plot_comparison(rows: list, path: str) -> None:
    cases = sorted({(r["channel"], r["delay_s"]) for r in rows}, key=lambda c: c[1])
    fig, axes = plt.subplots(1, len(COLUMNS), figsize=(11, 3.6))
    width = 0.38
    for ax, (key, label) in zip(axes, COLUMNS):
        for j, sensing in enumerate(("ground_truth", "estimated")):
            values = [
                next(
                    (
                        r[key]
                        for r in rows
                        if (r["channel"], r["delay_s"]) == c and r["sensing"] == sensing
                    ),
                    np.nan,
                )
                for c in cases
            ]
            ax.bar(
                np.arange(len(cases)) + (j - 0.5) * width,
                values,
                width,
                label=sensing.replace("_", " "),
            )
        ax.set_xticks(range(len(cases)), [f"{c}\n{d:g} s" for c, d in cases], fontsize=8)
        ax.set_ylabel(label, fontsize=8)
    axes[0].legend(fontsize=8)
    fig.suptitle("Experiment 3 (unknown obstacle): sensed as the hardware is, and ground truth")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_contact_estimate(run, path: str) -> None:
    s = run.signals
    true = section_moment(run.model, s["slave_contact_forces"])
    estimated = section_moment(run.model, s["estimated_contact_forces"])
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, ("u", "v"))):
        ax.plot(run.times, true[:, k], "k", lw=1.5, label="true (the simulated plane)")
        ax.plot(run.times, estimated[:, k], "C1", lw=1, label="contact estimator")
        ax.set_ylabel(f"distal contact moment, {name} [N m]")
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time [s]")
    fig.suptitle(
        f"Momentum observer on the state estimate, {run.config.channel.name} channel, "
        f"{run.config.master_to_slave.delay:g} s delay"
    )
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


@records_runs
def main(argv: Optional[list] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "estimated_teleoperation"))
    args = parser.parse_args(argv)
    try:
        settings = settings_from(args, EstimatedTeleopStudy, EstimatedTeleopStudy.quick_study)
    except ValueError as error:
        parser.error(str(error))
    out = args.out
    os.makedirs(out, exist_ok=True)
    rows, runs = run_study(settings, progress=lambda text: print(text, flush=True))
    rows_json = [
        {k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()} for r in rows
    ]  # NaN (no estimate on ground truth) as null
    write_text_atomic(
        os.path.join(out, "summary.json"), json.dumps(rows_json, indent=2, allow_nan=False) + "\n"
    )
    comparison = os.path.join(out, "comparison.png")
    plot_comparison(rows, comparison)
    estimated = [run for (c, d, sensing), run in runs.items() if sensing == "estimated"]
    figures = [comparison]
    if estimated:
        figures.append(os.path.join(out, "contact_estimate.png"))
        plot_contact_estimate(estimated[0], figures[-1])
    finish_run(out, settings.quick, argv if argv is not None else sys.argv[1:], settings)
    for r in rows:
        print(
            f"{r['channel']:>15} {r['delay_s']:4.1f} s {r['sensing']:>12}: direction error "
            f"{r['obstacle_direction_error_deg']:6.2f} deg, contact fraction "
            f"{r['contact_force_fraction']:.2f}, felt {r['felt_contact_force_N']:.2f} N, contact "
            f"estimate error {r['contact_estimate_error']:.3f} of its peak"
        )
    print("wrote " + " and ".join(figures))


if __name__ == "__main__":
    main()
