"""Direct, wave and model-mediated teleoperation side by side in experiment 3 (2.2.9.3) at 0.1,
0.5 and 2 s one-way delay, each also with 50 ms jitter (``continuum_drake.experiments.channels``,
settings ``ChannelStudy``); then what model mediation gets wrong: the obstacle receding, a
second obstacle appearing.

Writes under out/channels/: channels.csv and channels.md (every metric of ``METRICS`` per
channel, delay and jitter), channels.png (the metrics against delay), failures.png (felt force,
slave contact and the rendered model's weight over time around the change), summary.json (with
the nonlinear check of the model updates: stable or not over update gains, rates and delays)
and run.json; prints the table.

    python diagrams/channels.py [--out out/channels] [--quick] [--config FILE.yaml] [--print-config]
"""

import argparse
import csv
import io
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.experiments.channels import (  # noqa: E402
    FAILURES,
    METRICS,
    ChannelStudy,
    contact_mask,
    failure_config,
    felt_model_recovery,
    run_channel_case,
    update_stability,
    wrong_feel_runs,
)
from continuum_drake.experiments.scripting import (
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)  # noqa: E402
from continuum_drake.experiments.teleoperation import felt_forces, run_config  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.validation import validate_config  # noqa: E402

LABELS = {
    "felt_contact_force_N": "felt force at contact [N per cable]",
    "felt_contact_stiffness_N_per_m": "felt contact stiffness [N/m]",
    "free_space_felt_inertia_kg_m2": "extra free-space inertia [kg m^2]",
    "position_drift_rad": "master-slave drift, RMS [rad]",
    "obstacle_direction_error_deg": "obstacle direction error [deg]",
    "contact_force_fraction": "force delivered during contact",
}
COLORS = {"direct": "tab:blue", "wave": "tab:orange", "model_mediated": "tab:green"}


def _format(value):
    if isinstance(value, bool):
        return "yes" if value else "NO"
    return (
        "n/a"
        if value is None or (isinstance(value, float) and math.isnan(value))
        else f"{value:.3g}"
    )


def run_cases(settings, say):
    rows = []
    cases = settings.cases()
    for k, (channel, delay, jitter) in enumerate(cases):
        metrics, _ = run_channel_case(settings, channel, delay, jitter)
        rows.append({"channel": channel, "delay_s": delay, "jitter_s": jitter, **metrics})
        say(
            f"[{k + 1}/{len(cases)}] {channel:15s} delay {delay:g} s jitter {jitter:g} s: "
            + ", ".join(f"{m} {_format(metrics[m])}" for m in METRICS)
        )
    return rows


def plot_metrics(rows, settings):
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    for ax, metric in zip(axes.ravel(), LABELS):
        for channel in settings.channels:
            for jitter, style in ((0.0, "-o"), (settings.jitter, "--s")):
                selected = [r for r in rows if r["channel"] == channel and r["jitter_s"] == jitter]
                if not selected or (jitter == settings.jitter and jitter == 0.0 and style == "--s"):
                    continue
                values = [r[metric] if r[metric] == r[metric] else np.nan for r in selected]
                label = f"{channel}" + (f", {1e3 * jitter:g} ms jitter" if jitter else "")
                ax.plot(
                    [r["delay_s"] for r in selected],
                    values,
                    style,
                    color=COLORS[channel],
                    label=label,
                    alpha=1.0 if jitter == 0 else 0.6,
                )
        ax.set_xscale("log")
        if metric == "felt_contact_stiffness_N_per_m":
            ax.set_yscale("symlog", linthresh=10)
        ax.set_xlabel("one-way delay [s]")
        ax.set_title(LABELS[metric], fontsize=9)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(
        "Experiment 3 (unknown plane) over a delayed link: direct, wave and model-mediated channels"
    )
    fig.tight_layout()
    return fig


def run_failures(settings, say):
    fig, axes = plt.subplots(len(FAILURES), 1, figsize=(11, 3.3 * len(FAILURES)), sharex=True)
    results = {}
    for ax, failure in zip(np.atleast_1d(axes), FAILURES):
        result = run_config(failure_config(settings, failure))
        change = settings.change_time
        recovery, error = felt_model_recovery(result, change)
        runs = [r for r in wrong_feel_runs(result) if r[0] >= change]
        results[failure] = {
            "recovery_s": recovery,
            "transient_force_error_N": error,
            "wrong_runs_after_change": runs,
            "obstacle_direction_error_deg": result.summary.get("obstacle_direction_error_deg"),
        }
        say(
            f"{failure}: felt model right again {recovery:.2f} s after the change, transient force "
            f"error {error:.2f} N per cable"
        )
        t = result.times
        ax.plot(
            t,
            felt_forces(result).max(axis=1),
            color="tab:green",
            label="largest felt cable force [N]",
        )
        ax.fill_between(
            t, 0, 8 * contact_mask(result), color="0.85", label="slave touches (paired in time)"
        )
        ax.plot(
            t,
            8 * result.signals["rendered_model"][:, 0],
            ":",
            color="k",
            label="rendered model weight (x 8)",
        )
        for start, end, _ in runs:
            ax.axvspan(start, end, color="tab:red", alpha=0.2)
        ax.axvline(change, color="tab:red", lw=1)
        ax.set_title(
            f"{failure.replace('_', ' ')} at {change:g} s ({settings.failure_delay:g} s delay): "
            f"right again after {recovery:.1f} s, transient error {error:.1f} N "
            "(red: felt wrongly)",
            fontsize=9,
        )
        ax.set_ylabel("N")
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[-1].set_xlabel("time [s]")
    fig.tight_layout()
    return fig, results


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "channels"))
    args = parser.parse_args(argv)
    try:
        settings = validate_config(settings_from(args, ChannelStudy, ChannelStudy.quick_study))
    except ValueError as error:
        parser.error(str(error))
    os.makedirs(args.out, exist_ok=True)
    rows = run_cases(settings, print)
    columns = ["channel", "delay_s", "jitter_s", *METRICS]
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns)
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(os.path.join(args.out, "channels.csv"), text.getvalue())
    table = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    table += [
        "| " + " | ".join(_format(r[c]) if c not in ("channel",) else r[c] for c in columns) + " |"
        for r in rows
    ]
    write_text_atomic(os.path.join(args.out, "channels.md"), "\n".join(table) + "\n")
    print("\n".join(table))
    save_figure_atomic(
        plot_metrics(rows, settings), os.path.join(args.out, "channels.png"), dpi=110
    )
    fig, failures = run_failures(settings, print)
    save_figure_atomic(fig, os.path.join(args.out, "failures.png"), dpi=110)
    stability = update_stability(
        settings,
        lambda done, total, row: print(
            f"update stability [{done}/{total}] delay {row['delay_s']:g} s, gain "
            f"{row['update_gain_rad_per_s']:g} rad/s, rate {row['update_rate_Hz']:g} Hz: stable "
            f"{row['stable']}, chatter {row['chatter_N']:.3f} N, direction error "
            f"{row['obstacle_direction_error_deg']:.1f} deg"
        ),
    )
    summary = {
        "quick": settings.quick,
        "cases": rows,
        "failures": failures,
        "update_stability": stability,
    }
    write_text_atomic(
        os.path.join(args.out, "summary.json"),
        json.dumps(
            summary,
            indent=2,
            default=lambda x: None if isinstance(x, float) and math.isnan(x) else x,
        ),
    )
    finish_run(args.out, settings.quick, argv if argv is not None else sys.argv[1:], settings)
    plt.close("all")
    return summary


if __name__ == "__main__":
    main()
