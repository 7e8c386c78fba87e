"""The tendon-driven Tendril (4.1.3; docs/tendons.md): statics against MuJoCo, tension against
shape, displacement against tension control under a tip load, friction hysteresis, KMF
inspection (4.3.3), experiment 3 of 2.2.9 with the Tendril as the HaptOct's slave.

    python diagrams/tendril.py [--quick] [--config FILE.yaml] [--out out/tendril] [--bag DIR]

Writes out/tendril/statics_vs_mujoco.png, tension_shape.png, tip_load.png,
friction_hysteresis.png, kmf_inspection.png, results.md and run.json; prints the results. The
settings are ``continuum_drake.experiments.tendril.TendrilStudy`` (``--print-config``).
"""

import argparse
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.experiments.scripting import (  # noqa: E402
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)
from continuum_drake.experiments.tendril import (  # noqa: E402
    MODULE_RACKS,
    TendrilStudy,
    friction_hysteresis,
    kmf_inspection,
    statics_against_mujoco,
    teleoperation_experiment_3,
    tension_sweep,
    tip_load_response,
)
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.visualization import SECTION_COLORS  # noqa: E402


def plot_statics(statics, path):
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.bar(np.arange(len(statics["errors"])), statics["errors"], color="tab:blue")
    ax.axhline(0.005, color="tab:red", ls="--", label="target 0.005")
    ax.set_yscale("log")
    ax.set_xlabel("random tension set")
    ax.set_ylabel("tip difference / robot length [-]")
    ax.set_title("static tip: routing model against MuJoCo's spatial tendons")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def plot_sweep(sweep, path):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    t = sweep["tensions"]
    for i in range(sweep["bends"].shape[1]):
        color = SECTION_COLORS[i % len(SECTION_COLORS)]
        axes[0].plot(t, sweep["bends"][:, i, 0], "-", color=color, label=f"section {i} U")
        axes[0].plot(t, sweep["bends"][:, i, 1], "--", color=color, label=f"section {i} V")
    axes[0].set_xlabel(f"tension of tendon {sweep['tendon']} (section {sweep['section']}) [N]")
    axes[0].set_ylabel("section bend [rad]")
    axes[0].set_title("one tendon bends every section it passes (coupling)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[0].grid(alpha=0.3)
    shades = plt.cm.viridis(np.linspace(0, 1, len(t)))
    for k in range(0, len(t), max(1, len(t) // 5)):
        b = sweep["backbones"][k]
        axes[1].plot(b[:, 1], b[:, 2], "-o", ms=2, color=shades[k], label=f"{t[k]:.2f} N")
    axes[1].set_aspect("equal")
    axes[1].set_xlabel("y [m]")
    axes[1].set_ylabel("z [m]")
    axes[1].set_title("backbone (side view)")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def plot_load(runs, load, path):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for control, run in runs.items():
        start = np.searchsorted(run["times"], run["times"][-1] / 2) - 1
        deflection = np.linalg.norm(run["tip"] - run["tip"][start], axis=1)
        axes[0].plot(run["times"], 1e3 * deflection, label=f"{control} control")
        axes[1].plot(run["times"], run["tensions"].max(axis=1), label=f"{control}: largest")
    for ax in axes:
        on = run["times"][-1] / 2
        ax.axvline(on, color="0.6", lw=0.8, label=f"{load:g} N tip load on")
        ax.set_xlim(0.6 * on, run["times"][-1])
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("tip displacement from before the load [mm]")
    axes[0].set_title("holding a shape under a tip load")
    axes[1].set_ylabel("tension [N]")
    axes[1].set_title("the largest tendon tension")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def plot_hysteresis(curves, path):
    fig, ax = plt.subplots(figsize=(6, 4))
    for friction, run in curves.items():
        ax.plot(run["tensions"], run["bends"], label=f"mu = {friction:g}")
    ax.set_xlabel("tendon 0 tension at the motor [N]")
    ax.set_ylabel("section bend towards tendon 0 [rad]")
    ax.set_title("capstan friction: loading and unloading part")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def _box_edges(ax, size, centre):
    s, c = np.asarray(size) / 2, np.asarray(centre)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s + c
    for i in range(8):
        for j in range(i + 1, 8):
            if np.sum(np.abs(np.sign(corners[i] - c) - np.sign(corners[j] - c)) > 0) == 1:
                ax.plot(*zip(corners[i], corners[j]), color="0.6", lw=0.6)


def plot_inspection(run, path):
    fig = plt.figure(figsize=(11, 4.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for size, centre in MODULE_RACKS:
        _box_edges(ax, size, centre)
    for k, (point, backbone) in enumerate(zip(run["points"], run["backbones"])):
        ax.plot(*backbone.T, "-", color=SECTION_COLORS[k % len(SECTION_COLORS)], lw=1.5)
        v, t = np.asarray(point.viewpoint), np.asarray(point.target)
        ax.plot(*zip(v, t), ":", color="k", lw=0.8)
        ax.scatter(*t, color="tab:red", s=20, label="targets" if k == 0 else None)
        ax.scatter(*v, color="k", s=8, label="viewpoints" if k == 0 else None)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("the Tendril at each inspection point (racks: grey)")
    ax.legend(fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    goals = np.array([list(p.viewpoint) for p in run["points"]])
    index = np.clip(run["goal_index"].astype(int), 0, len(goals) - 1)
    tip_error = np.linalg.norm(run["task"][:, :3] - goals[index], axis=1)
    ax2.semilogy(run["times"], 1e3 * tip_error, label="tip to viewpoint [mm]")
    ax2.semilogy(
        run["times"], 1e3 * np.abs(run["task"][:, 3:]).max(axis=1), label="view term [mm of task]"
    )
    for t in run["times"][np.flatnonzero(np.diff(run["goal_index"]) > 0) + 1]:
        ax2.axvline(t, color="0.7", lw=0.8)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("task error")
    ax2.set_title(
        f"KMF: {run['reached']}/{len(goals)} points, median tip error "
        f"{run['median_tip_error_mm']:.1f} mm"
    )
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def loop_width(run):
    """The largest bend difference [rad] between loading and unloading at equal tension."""
    n = len(run["tensions"]) // 2
    up_t, up_b = run["tensions"][:n], run["bends"][:n]
    down_t, down_b = run["tensions"][n:][::-1], run["bends"][n:][::-1]
    grid = np.linspace(max(up_t.min(), down_t.min()), min(up_t.max(), down_t.max()), 50)
    return float(np.abs(np.interp(grid, up_t, up_b) - np.interp(grid, down_t, down_b)).max())


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "tendril"))
    args = parser.parse_args(argv)
    study = settings_from(args, TendrilStudy, TendrilStudy.quick_study)
    os.makedirs(args.out, exist_ok=True)

    def say(message):
        print(message, file=sys.stderr, flush=True)

    say(f"statics against MuJoCo: {study.statics_sets} tension sets")
    statics = statics_against_mujoco(
        study.tendril, study.statics_sets, study.max_tension, study.seed
    )
    plot_statics(statics, os.path.join(args.out, "statics_vs_mujoco.png"))
    say("tension sweep")
    sweep = tension_sweep(study.tendril, peak=study.max_tension / 2)
    plot_sweep(sweep, os.path.join(args.out, "tension_shape.png"))
    runs = {}
    for control in ("tension", "displacement"):
        say(f"tip load, {control} control ({study.load_duration:g} s)")
        runs[control] = tip_load_response(
            control, study.tendril, study.tip_load, study.load_duration
        )
    plot_load(runs, study.tip_load, os.path.join(args.out, "tip_load.png"))
    curves = {}
    for friction in (0.0, study.friction):
        say(f"friction hysteresis, mu = {friction:g} ({study.hysteresis_period:g} s)")
        curves[friction] = friction_hysteresis(
            friction, study.hysteresis_period, study.hysteresis_peak, config=study.tendril
        )
    plot_hysteresis(curves, os.path.join(args.out, "friction_hysteresis.png"))
    say(f"KMF inspection, {study.inspection_points} points")
    inspection = kmf_inspection(count=study.inspection_points, seed=study.inspection_seed)
    plot_inspection(inspection, os.path.join(args.out, "kmf_inspection.png"))
    lines = [
        "| result | value |",
        "|---|---|",
        f"| largest static tip difference against MuJoCo / length | {statics['largest']:.2e} |",
        f"| largest section bend of those sets [rad] | {statics['largest_bend_rad']:.2f} |",
    ]
    for control, run in runs.items():
        lines.append(
            f"| tip displacement under {study.tip_load:g} N, {control} control [mm] | "
            f"{1e3 * run['tip_deflection_m']:.1f} |"
        )
    for friction, run in curves.items():
        lines.append(f"| hysteresis loop width, mu = {friction:g} [rad] | {loop_width(run):.4f} |")
    lines.append(
        f"| KMF inspection: points reached | {inspection['reached']}/{study.inspection_points} |"
    )
    lines.append(
        f"| KMF inspection: median settled tip error [mm] | "
        f"{inspection['median_tip_error_mm']:.1f} |"
    )
    lines.append(
        f"| KMF inspection: largest view offset [% of image width] | "
        f"{100 * inspection['largest_view_offset']:.2f} |"
    )
    teleoperation = {}
    for control in ("displacement", "tension"):
        say(f"experiment 3 with the Tendril as the slave, {control} control, 0.1 s delay")
        teleoperation[control] = summary = teleoperation_experiment_3(
            control, 0.1, 6.0 if study.quick else None
        )
        error = summary.get("obstacle_direction_error_deg", float("nan"))
        lines.append(
            f"| experiment 3, Tendril slave, {control} control: obstacle direction error [deg], "
            f"felt impulse while touching, largest felt force [N] | {error:.1f}, "
            f"{summary.get('contact_force_fraction', float('nan')):.3f}, "
            f"{summary['max_cable_force_N']:.2f} |"
        )
    text = "\n".join(lines) + "\n"
    write_text_atomic(os.path.join(args.out, "results.md"), text)
    print(text)
    finish_run(args.out, study.quick, argv, study)
    return {
        "statics": statics,
        "runs": runs,
        "curves": curves,
        "inspection": inspection,
        "teleoperation": teleoperation,
    }


if __name__ == "__main__":
    main()
