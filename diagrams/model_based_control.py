"""The model-based controllers side by side (3.5, 5.2; docs/control.md): today's PD, KMF,
reaction cancelling, the adaptive feed-forward and model predictive control on the OctArm,
on the 4.2.5 line and lemniscate (the arm hanging) and on experiment 1's distal step, each with
the exact model, with the model 20 % off the plant, and on the noisy sensors' estimates; the
same rows on the tendon-driven Tendril's line and circle (its tensions; its noisy load cells and
encoders through the TendonStateEstimator).

    python diagrams/model_based_control.py [--quick] [--config FILE.yaml] [--out DIR] [--bag DIR]

Writes out/model_based_control/tip_paths.png, tip_errors.png, distal_step.png, results.md,
rows.json and run.json; prints the table; with ``--bag`` every run is recorded as a rosbag2.
The settings are ``continuum_drake.experiments.model_based_control.ModelBasedControlStudy``
(``--print-config``).
"""

import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.experiments.model_based_control import (  # noqa: E402
    APPROACH_TIME,
    STEP_TIME,
    ModelBasedControlStudy,
    kmf_path_tracking,
    step_under,
    tendril_distal_step,
    tendril_kmf_path_tracking,
    tendril_path_tracking,
    tip_path_tracking,
)
from continuum_drake.experiments.scripting import (  # noqa: E402
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402

COLORS = {
    "pd": "tab:gray",
    "tendon_controller": "tab:gray",
    "kmf": "tab:purple",
    "reaction_cancelling": "tab:orange",
    "adaptive": "tab:green",
    "mpc": "tab:blue",
}


def plot_paths(runs, path):
    names = list(dict.fromkeys(name for name, _ in runs))
    columns = 2
    rows = (len(names) + columns - 1) // columns
    fig, axes = plt.subplots(rows, columns, figsize=(6.5 * columns, 4.5 * rows), squeeze=False)
    for ax in axes.ravel()[len(names) :]:
        ax.set_visible(False)
    for ax, path_name in zip(axes.ravel(), names):
        mine = {which: run for (name, which), run in runs.items() if name == path_name}
        goals = next(iter(mine.values()))["path"]
        lap = {
            which: run["tips"][run["times"] >= (0.0 if which == "kmf" else APPROACH_TIME)]
            for which, run in mine.items()
        }
        # The view: the two axes the path spans (a line's second: where the controllers' tips
        # spread most; KMF's exploration does not choose it).
        tracked = [tips for which, tips in lap.items() if which != "kmf"]
        spread = np.ptp(goals, axis=0) + 1e-3 * np.ptp(np.vstack([goals, *tracked]), axis=0)
        i, j = sorted(np.argsort(spread)[-2:])
        for which, tips in lap.items():
            ax.plot(tips[:, i], tips[:, j], "-", lw=1, color=COLORS[which], label=which)
        ax.plot(goals[:, i], goals[:, j], "k.--", lw=0.8, ms=5, label="path")
        frame = "base" if path_name.startswith("tendril") else "camera"
        ax.set_xlabel(f"{'xyz'[i]} ({frame} frame) [m]")
        ax.set_ylabel(f"{'xyz'[j]} ({frame} frame) [m]")
        ax.set_title(f"{path_name}: the tip over the lap, exact model")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def plot_errors(rows, conditions, path):
    paths = sorted({row["path"] for row in rows if not row["path"].endswith("distal step")})
    fig, axes = plt.subplots(1, len(paths), figsize=(6 * len(paths), 4), squeeze=False)
    for ax, path_name in zip(axes[0], paths):
        mine = [r for r in rows if r["path"] == path_name]
        names = list(dict.fromkeys(r["controller"] for r in mine))
        width = 0.8 / len(conditions)
        for k, condition in enumerate(conditions):
            wanted = "model-free" if condition == "nominal" else condition
            values = [
                next(
                    (
                        1e3 * r["rms_m"]
                        for r in mine
                        if r["controller"] == n and r["condition"] in (condition, wanted)
                    ),
                    np.nan,
                )
                for n in names
            ]
            ax.bar(np.arange(len(names)) + k * width, values, width, label=condition)
        ax.set_xticks(np.arange(len(names)) + 0.4 - width / 2)
        ax.set_xticklabels(names, rotation=20, fontsize=8)
        ax.set_yscale("log")
        ax.set_ylabel("tip RMS distance to the path [mm]")
        ax.set_title(path_name)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def plot_step(steps, path):
    fig, ax = plt.subplots(figsize=(7, 4))
    for which, run in steps.items():
        t = run["times"]
        ax.plot(
            t,
            1e3 * np.hypot(run["proximal"][:, 0], run["proximal"][:, 1]),
            color=COLORS[which],
            label=which,
        )
    ax.axvline(STEP_TIME, color="k", ls=":", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("proximal section bend |(U, V)| [mrad]")
    ax.set_title("experiment 1: the proximal section's reaction to a distal step")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def path_row(path_name, controller, condition, run):
    """One row of the path table: its labels and the run's figures."""
    keys = ("rms_m", "worst_m", "effort", "solve_ms_p99", "real_time_factor")
    figures = {k: run[k] for k in keys if k in run}
    return {"path": path_name, "controller": controller, "condition": condition, **figures}


def table(rows):
    lines = [
        "| path | controller | condition | tip RMS [mm] | worst [mm] | proximal reaction [mrad] "
        "| effort | solve p99 [ms] | x real time |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def cell(value, scale=1.0, digits=2):
        return "-" if value is None else f"{scale * value:.{digits}f}"

    for r in rows:
        lines.append(
            f"| {r['path']} | {r['controller']} | {r['condition']} | {cell(r.get('rms_m'), 1e3)} | "
            f"{cell(r.get('worst_m'), 1e3)} | {cell(r.get('proximal_peak_rad'), 1e3)} | "
            f"{cell(r.get('effort'), 1.0, 3)} | {cell(r.get('solve_ms_p99'))} | "
            f"{cell(r.get('real_time_factor'))} |"
        )
    return "\n".join(lines) + "\n"


def kmf_conditions(study):
    """The conditions KMF runs under: it has no model for "model_error" to change."""
    return [c for c in study.conditions if c != "model_error"]


def kmf_row(path_name, kmf, condition):
    """The table's row of a KMF run on a path ("nominal" is labelled model-free)."""
    return {
        "path": path_name,
        "controller": "kmf",
        "condition": "model-free" if condition == "nominal" else condition,
        "rms_m": kmf["rms_m"],
        "worst_m": kmf["worst_m"],
        "goals_reached": kmf["goals_reached"],
    }


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "model_based_control"))
    args = parser.parse_args(argv)
    study = settings_from(args, ModelBasedControlStudy, ModelBasedControlStudy.quick_study)
    os.makedirs(args.out, exist_ok=True)

    def say(message):
        print(message, file=sys.stderr, flush=True)

    rows, runs, steps = [], {}, {}
    for path_name in study.paths:
        for condition in kmf_conditions(study):
            say(f"KMF on the {path_name}, {condition} (at most {study.kmf_duration:g} s)")
            kmf = kmf_path_tracking(path_name, duration=study.kmf_duration, condition=condition)
            if condition == "nominal":
                runs[(path_name, "kmf")] = kmf
            rows.append(kmf_row(path_name, kmf, condition))
        for controller in study.controllers:
            for condition in study.conditions:
                say(f"{controller} on the {path_name}, {condition} ({study.lap_time:g} s lap)")
                run = tip_path_tracking(controller, path_name, study.lap_time, condition)
                if condition == "nominal":
                    runs[(path_name, controller)] = run
                rows.append(path_row(path_name, controller, condition, run))
    for path_name in study.tendril_paths:
        for condition in kmf_conditions(study):
            duration = study.tendril_kmf_duration
            say(f"KMF on the Tendril's {path_name}, {condition} (at most {duration:g} s)")
            kmf = tendril_kmf_path_tracking(path_name, duration, condition=condition)
            if condition == "nominal":
                runs[(f"tendril {path_name}", "kmf")] = kmf
            rows.append(kmf_row(f"tendril {path_name}", kmf, condition))
        for controller in study.controllers:
            for condition in study.conditions:
                lap = study.tendril_lap_time
                say(f"the Tendril, {controller}, on the {path_name}, {condition} ({lap:g} s lap)")
                run = tendril_path_tracking(controller, path_name, lap, condition)
                name = "tendon_controller" if controller == "pd" else controller
                if condition == "nominal":
                    runs[(f"tendril {path_name}", name)] = run
                rows.append(path_row(f"tendril {path_name}", name, condition, run))
    for controller in study.controllers:
        for condition in study.conditions:
            say(f"{controller}, experiment 1 distal step, {condition}")
            step = step_under(controller, condition, study)
            if condition == "nominal":
                steps[controller] = step
            rows.append(
                {
                    "path": "distal step",
                    "controller": controller,
                    "condition": condition,
                    "proximal_peak_rad": step["proximal_peak_rad"],
                    "distal_final_rad": step["distal_final_rad"],
                    "real_time_factor": step["real_time_factor"],
                }
            )
    for controller in study.controllers:
        for condition in study.conditions:
            say(f"the Tendril, {controller}, experiment 1 distal step, {condition}")
            step = tendril_distal_step(
                controller, study.tendril_step_bend, study.step_duration, condition
            )
            rows.append(
                {
                    "path": "tendril distal step",
                    "controller": "tendon_controller" if controller == "pd" else controller,
                    "condition": condition,
                    "proximal_peak_rad": step["proximal_peak_rad"],
                    "distal_final_rad": step["distal_final_rad"],
                    "real_time_factor": step["real_time_factor"],
                }
            )
    plot_paths(runs, os.path.join(args.out, "tip_paths.png"))
    plot_errors(rows, study.conditions, os.path.join(args.out, "tip_errors.png"))
    plot_step(steps, os.path.join(args.out, "distal_step.png"))
    text = table(rows)
    write_text_atomic(os.path.join(args.out, "results.md"), text)
    write_text_atomic(os.path.join(args.out, "rows.json"), json.dumps(rows, indent=1) + "\n")
    print(text)
    finish_run(args.out, study.quick, argv, study)
    return rows


if __name__ == "__main__":
    main()
