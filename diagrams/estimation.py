"""The dynamic state estimator on the moving OctArm of Table 3.2 (docs/estimation.md).

The settings are ``continuum_drake.experiments.estimation_tracking.EstimationStudy``: the
experiments of Table 3.2 on the hanging two-section OctArm, its noisy encoders, gyroscopes and
accelerometers, and both the extended Kalman filter and the static estimator of 3.3, each with
the plant's model and with stiffness and mass off by +-20 %. Writes <out>/summary.json (RMS
errors, NEES, normalised errors), <out>/tracking.png (experiment 7's distal joint, true and
estimated, and the errors over time), <out>/errors.png (static over dynamic, every experiment),
<out>/smoother.png (the filter against the batch smoother over the same log, experiment 7) and
<out>/run.json.

    python diagrams/estimation.py [--out out/estimation] [--config FILE.yaml] [--print-config]
                                  [--quick]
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

from continuum_drake.experiments.estimation_tracking import EstimationStudy, run_study  # noqa: E402
from continuum_drake.experiments.scripting import (
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402

LABELS = {
    "plant_model": "the plant's model",
    "stiffer_lighter": "stiffness +20 %, mass -20 %",
    "softer_heavier": "stiffness -20 %, mass +20 %",
}


def plot_tracking(runs: dict, path: str, joint: int = 6) -> None:
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    first = next(iter(runs.values()))
    top.plot(first["times"], first["truth"][:, joint], "k", lw=2, label="true (simulated plant)")
    for name, run in runs.items():
        (line,) = top.plot(
            run["times"], run["estimate"][:, joint], "--", label=f"filter, {LABELS[name]}"
        )
        top.plot(
            run["times"],
            run["static"][:, joint],
            ":",
            color=line.get_color(),
            label=f"static estimator of 3.3, {LABELS[name]}",
        )
        nq = run["truth"].shape[1] // 2
        error = np.sqrt(((run["estimate"][:, :nq] - run["truth"][:, :nq]) ** 2).mean(axis=1))
        bottom.semilogy(run["times"], np.maximum(error, 1e-6), label=LABELS[name])
    top.set_ylabel(f"q[{joint}] (distal section, u) [rad]")
    top.legend(fontsize=7)
    bottom.set_ylabel("filter's RMS error of q [rad]")
    bottom.set_xlabel("time [s]")
    bottom.legend(fontsize=8)
    fig.suptitle("Experiment 7 of Table 3.2: the extended Kalman filter and the static estimator")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_smoother(runs: dict, path: str, joint: int = 6) -> None:
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    right = runs["plant_model"]
    times, N = right["smoother_times"], len(right["smoother_times"])
    truth = right["filter_truth"][:N]
    top.plot(times, truth[:, joint], "k", lw=2, label="true (simulated plant)")
    top.plot(times, right["filter_x"][:N, joint], "--", color="C0", label="filter")
    top.plot(times, right["smoother_x"][:, joint], ":", lw=2, color="C3", label="batch smoother")
    top.set_ylabel(f"q[{joint}] (distal section, u) [rad]")
    top.legend(fontsize=8, title="the plant's model", title_fontsize=8)
    nq = truth.shape[1] // 2
    for (name, run), color in zip(runs.items(), ("C0", "C1", "C2")):
        truth = run["filter_truth"][:N, :nq]
        for key, style, kind in (("filter_x", "--", "filter"), ("smoother_x", "-", "smoother")):
            error = np.sqrt(((run[key][:N, :nq] - truth) ** 2).mean(axis=1))
            bottom.semilogy(
                times,
                np.maximum(error, 1e-6),
                style,
                color=color,
                label=f"{kind}, {LABELS[name]}",
            )
    bottom.set_ylabel("RMS error of q [rad]")
    bottom.set_xlabel("time [s]")
    bottom.legend(fontsize=7, ncol=2)
    fig.suptitle("Experiment 7: the filter against the batch smoother over the same log")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_errors(summary: dict, path: str) -> None:
    experiments = list(summary)
    names = list(next(iter(summary.values())))
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / (2 * len(names))
    x = np.arange(len(experiments))
    for k, name in enumerate(names):
        pairs = (
            ("rms_orientation_error_rad", "filter"),
            ("static_rms_orientation_error_rad", "static"),
        )
        for j, (key, kind) in enumerate(pairs):
            values = [1e3 * summary[e][name][key] for e in experiments]
            ax.bar(
                x + (2 * k + j - len(names) + 0.5) * width,
                values,
                width,
                label=f"{kind}, {LABELS[name]}",
                hatch="//" if kind == "static" else None,
            )
    ax.set_xticks(x, experiments)
    ax.set_yscale("log")
    ax.set_ylabel("RMS orientation error [mrad]")
    ax.set_xlabel("Table 3.2 experiment")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("Section midpoint and tip orientations: filter against the static estimator")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


@records_runs
def main(argv: Optional[list] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "estimation"))
    args = parser.parse_args(argv)
    try:
        settings = settings_from(args, EstimationStudy, EstimationStudy.quick_study)
    except ValueError as error:
        parser.error(str(error))
    out = args.out
    os.makedirs(out, exist_ok=True)
    summary, runs = run_study(settings, progress=lambda text: print(text, flush=True))
    write_text_atomic(os.path.join(out, "summary.json"), json.dumps(summary, indent=2) + "\n")
    tracking, errors = os.path.join(out, "tracking.png"), os.path.join(out, "errors.png")
    plot_tracking(runs[f"exp{settings.experiments[-1]}"], tracking)
    plot_errors(summary, errors)
    smoothed = [n for n in settings.experiments if n in settings.smoother_experiments]
    if smoothed:
        plot_smoother(runs[f"exp{smoothed[-1]}"], os.path.join(out, "smoother.png"))
    finish_run(out, settings.quick, argv if argv is not None else sys.argv[1:], settings)
    for experiment, by_model in summary.items():
        for name, s in by_model.items():
            print(
                f"{experiment} {LABELS[name]:<28} orientation error: filter "
                f"{1e3 * s['rms_orientation_error_rad']:6.2f} mrad, static "
                f"{1e3 * s['static_rms_orientation_error_rad']:6.2f} mrad "
                f"({s['static_over_dynamic']:.2f} x); NEES {s['mean_nees']:.3g} "
                f"({s['nees_dof']} dof, {100 * s['nees_within_95']:.0f} % within 95 %)"
            )
            if "smoother" in s:
                m = s["smoother"]
                print(
                    f"     batch smoother over {m['duration_s']:g} s: "
                    f"{1e3 * m['smoother_rms_orientation_error_rad']:.2f} mrad, the filter "
                    f"{1e3 * m['filter_rms_orientation_error_rad']:.2f} mrad there "
                    f"({m['filter_over_smoother']:.2f} x)"
                )
    print(f"wrote {tracking} and {errors}")


if __name__ == "__main__":
    main()
