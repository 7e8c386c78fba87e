"""Delay and stability of the direct force-reflecting teleoperation loop (2.4, 5.1.1).

Linearises the multi-rate loop of Fig. 2.7 (2.5 kHz haptic, 26 Hz link, 2 ms slave, 4 ms
controller) about rest and maps its stability: spectral radius of the monodromy over
one-way delay x C_e and C_e x C_de, the critical delay of each C_e, the largest C_e stable at
0.1 s, the assembled linear model checked against the AutoDiffXd Jacobian of the whole
diagram, and three points checked against the nonlinear diagram. Also the largest passive wall
stiffness rendered locally (2.5 kHz) and over the link (26 Hz) by Colgate and Schenkel's
b > K T / 2 + B. Writes out/delay_stability/*.png and results.json.

    python diagrams/delay_stability.py [--quick] [--config FILE.yaml] [--out out/delay_stability]
        [--executor in-process | processes:N | tcp://scheduler:8786]
"""

import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.analysis import SEEDED_BLOCKS, SHARED_BLOCKS  # noqa: E402
from continuum_drake.executors import make_executor  # noqa: E402
from continuum_drake.experiments.delay_stability import DelayStabilityStudy, run_study  # noqa: E402
from continuum_drake.experiments.scripting import (
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)  # noqa: E402
from continuum_drake.network import WaveParams  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402


def stage_progress(stage, done, total):
    """One line per stage on stderr, updated in place."""
    print(
        f"\r  {stage}: {done}/{total}",
        end="\n" if done >= total else "",
        file=sys.stderr,
        flush=True,
    )


def plot_map(x, y, rho, xlabel, ylabel, title, path, xlog=True):
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    sigma = np.log(rho) / 0.192
    mesh = ax.pcolormesh(x, y, sigma, shading="auto", cmap="RdBu_r", vmin=-6, vmax=6)
    ax.contour(x, y, rho, levels=[1.0], colors="k", linewidths=1.5)
    fig.colorbar(mesh, ax=ax, label="growth rate sigma [1/s] (black: rho = 1)")
    if xlog:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_critical_delay(gains, critical_delay, path):
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(gains, [np.nan if c is None else c for c in critical_delay], "o-")
    ax.set_xscale("log")
    ax.set_xlabel("C_e [N/m]")
    ax.set_ylabel("critical one-way delay [s]")
    ax.set_title(
        "Smallest unstable delay per gain (none plotted: stable over the whole delay range)",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_mismatch(grid, check, path):
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    image = ax.imshow(np.log10(np.maximum(grid, 1e-17)), cmap="viridis", vmin=-17, vmax=-8)
    ax.set_xticks(range(len(SEEDED_BLOCKS)), SEEDED_BLOCKS, rotation=30)
    ax.set_yticks(range(len(SHARED_BLOCKS)), SHARED_BLOCKS)
    ax.set_xlabel("initial state block")
    ax.set_ylabel("state block after the ticks")
    fig.colorbar(image, ax=ax, label="log10 relative mismatch [-]")
    ax.set_title(
        f"Assembled model vs AutoDiffXd of the whole diagram\n{check['ticks']} ticks at "
        f"{check['one_way_delay_s']:g} s, C_e {check['C_e']:g} N/m",
        fontsize=9,
    )
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_validation(checks, traces, path):
    fig, axes = plt.subplots(1, len(checks), figsize=(4 * len(checks), 3.6), squeeze=False)
    for ax, c, (t, nonlinear, linear) in zip(axes[0], checks, traces):
        ax.semilogy(t, nonlinear, label="nonlinear diagram")
        ax.semilogy(t, linear, "--", label="linear model")
        ax.axvspan(*c["window_s"], color="0.9", label="fit window")
        ax.set_title(
            f"{c['label']}: C_e {c['C_e']:g} N/m, sigma {c['sigma_linear']:+.2f} vs "
            f"{c['envelope_rate_nonlinear']:+.2f} 1/s",
            fontsize=9,
        )
        ax.set_xlabel("time [s]")
    axes[0][0].set_ylabel("largest master deviation [rad or m]")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_wave_energy(cases, traces, path):
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for case, (t, energy) in zip(cases, traces):
        ax.plot(t, energy, label=case["label"])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("observed energy E [J]")
    ax.set_title(
        f"Wave channel (b = {WaveParams().b:g} N s/m per cable) with passivity control", fontsize=10
    )
    ax.legend(fontsize=8, title="one-way delay")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "delay_stability"))
    parser.add_argument(
        "--executor",
        default="in-process",
        help="where the map points run: in-process, processes[:N] (local workers) or a Dask "
        "scheduler address such as tcp://host:8786 (default in-process)",
    )
    args = parser.parse_args(argv)
    study = settings_from(args, DelayStabilityStudy, DelayStabilityStudy.quick_study)
    try:
        executor = make_executor(args.executor)
    except (ValueError, OSError) as error:
        parser.error(f"--executor: {error}")
    print(
        "delay-stability study (maps, largest stable gain, AutoDiffXd check"
        + (", validation, wave channel)" if study.validation or study.wave_cases else ")"),
        file=sys.stderr,
    )
    try:
        results, plots = run_study(study, stage_progress, executor)
    finally:
        executor.close()
    out = args.out
    plot_map(
        plots["gains"],
        plots["delays"],
        plots["rho_delay"],
        "C_e [N/m]",
        "one-way delay [s]",
        "Direct force reflection, 2.5 kHz haptic / 26 Hz link",
        os.path.join(out, "map_delay_Ce.png"),
    )
    plot_map(
        plots["gains"],
        plots["rates"],
        plots["rho_rate"],
        "C_e [N/m]",
        "C_de [N s/m]",
        "At 0.1 s one-way delay",
        os.path.join(out, "map_Ce_Cde.png"),
    )
    plot_critical_delay(
        plots["gains"], plots["critical_delay"], os.path.join(out, "critical_delay.png")
    )
    plot_mismatch(
        plots["mismatch"], results["autodiff_check"], os.path.join(out, "autodiff_check.png")
    )
    if "validation" in plots:
        plot_validation(
            results["validation"], plots["validation"], os.path.join(out, "validation.png")
        )
    if "wave" in plots:
        plot_wave_energy(results["wave"], plots["wave"], os.path.join(out, "wave_energy.png"))
    write_text_atomic(os.path.join(out, "results.json"), json.dumps(results, indent=2) + "\n")
    finish_run(out, study.quick, argv if argv is not None else sys.argv[1:], study)
    largest = results["largest_stable_C_e_at_0.1s"]
    print(
        f"largest C_e stable at 0.1 s one-way delay: {largest:.0f} N/m"
        if largest
        else "no crossing found"
    )
    if results["max_length_at_that_C_e"]:
        forces = {
            k: np.round(v["final_distal_forces_N"], 2).tolist()
            for k, v in results["max_length_at_that_C_e"].items()
        }
        print(
            "experiment 1 with the slave at that C_e and 0.1 s: final distal cable "
            f"forces {forces} N"
        )
    check = results["autodiff_check"]
    print(
        f"assembled linear model vs AutoDiffXd Jacobian of the whole diagram ({check['ticks']} "
        f"ticks): largest relative mismatch {check['max_relative_mismatch']:.1e}"
    )
    for c in results.get("validation", []):
        print(
            f"  {c['label']:<17} sigma linear {c['sigma_linear']:+.3f} 1/s, nonlinear "
            f"{c['envelope_rate_nonlinear']:+.3f} 1/s"
        )
    for c in results.get("wave", []):
        print(
            f"  wave {c['label']:<22} stable {c['stable']}, min energy "
            f"{c['min_observed_energy_J']:.2e} J, felt mass {c['felt_mass_kg']:.0f} kg, contact "
            f"stiffness {c['felt_stiffness_N_per_m']:.0f} N/m, drift {c['position_drift_rad']:.3f} "
            f"rad, obstacle direction error {c['obstacle_direction_error_deg']:.1f} deg"
        )
    walls = results["passive_wall_stiffness"]
    print(
        f"passive wall stiffness: {walls['local_2500Hz_N_per_m']:.0f} N/m locally, "
        f"{walls['over_link_26Hz_N_per_m']:.0f} N/m over the link"
    )
    print(f"wrote {out}/ in {results['wall_time_s']:.0f} s")


if __name__ == "__main__":
    main()
