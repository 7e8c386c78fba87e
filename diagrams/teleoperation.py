"""Bilateral teleoperation experiments of 2.2.9 (Figs. 2.9-2.11) on the Fig. 2.7 diagram.

    python diagrams/teleoperation.py unknown_obstacle --delay 0.1
    python diagrams/teleoperation.py max_length | known_obstacle | unknown_obstacle | all

Writes under out/teleoperation/: <experiment>[_delay<ms>]_*.png, a CSV of the logged
signals, a Meshcat replay (master left, slave right) and the block diagram
diagrams/teleoperation.svg; prints the summary figures.
"""

import argparse
import csv
import io
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.teleop import (  # noqa: E402
    DISTAL,
    EXPERIMENTS,
    bending_direction,
    build_teleoperation_diagram,
    experiment_config,
    simulate_teleoperation,
)

CABLE_COLORS = ("tab:blue", "tab:orange", "tab:green")


def plot_max_length(result, path):
    t, s = result.times, result.signals
    l_max = result.config.impedance.l_max[DISTAL]
    lengths = s["lengths"][:, 3 * DISTAL: 3 * DISTAL + 3]
    forces = s["forces"][:, 3 * DISTAL: 3 * DISTAL + 3]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    first = t[np.argmax(lengths.max(axis=1) > l_max)] if np.any(lengths > l_max) else None
    for k in range(3):
        axes[0].plot(t, 100 * lengths[:, k], color=CABLE_COLORS[k], label=f"cable {k + 1}")
        axes[1].plot(t, forces[:, k], color=CABLE_COLORS[k], label=f"cable {k + 1}")
    axes[0].axhline(100 * l_max, color="k", lw=0.8, ls=":", label="l_max")
    for ax in axes:
        if first is not None:
            ax.axvline(first, color="k", ls="--", lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("distal cable length [cm]")
    axes[1].set_ylabel("cable force [N]")
    axes[1].axhline(3.0, color="0.6", lw=0.8)
    axes[1].set_xlabel("time [s]")
    axes[0].set_title("Experiment 1 (Fig. 2.9): maximum length enforcement, l_max = 13 cm")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_obstacle(result, path):
    t, s = result.times, result.signals
    q = s["master"][:, 3 * DISTAL: 3 * DISTAL + 2]
    forces = s["forces"]
    distal = forces[:, 3 * DISTAL: 3 * DISTAL + 3]
    unknown = result.config.experiment == "unknown_obstacle"
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axes[0].plot(t, q[:, 0], label="u (master distal)")
    axes[0].plot(t, q[:, 1], label="v (master distal)")
    axes[0].set_ylabel("[rad]")
    shown = forces if unknown else distal
    for k in range(shown.shape[1]):
        section, cable = divmod(k, 3) if unknown else (DISTAL, k)
        axes[1].plot(t, shown[:, k], color=CABLE_COLORS[cable], alpha=0.4 + 0.3 * (section == DISTAL) if unknown else 1.0,
                     label=f"section {section + 1} cable {cable + 1}" if unknown else f"cable {cable + 1}")
    axes[1].set_ylabel("cable force [N]")
    axes[1].legend(fontsize=7, ncol=3)
    # Combined, scaled plot (Fig. 2.11c): motion with the total force as a shaded band.
    total = forces.sum(axis=1)
    scale = np.abs(q).max() / max(total.max(), 1e-12)
    axes[2].plot(t, q[:, 0], label="u")
    axes[2].plot(t, q[:, 1], label="v")
    axes[2].fill_between(t, 0, total * scale, color="tab:red", alpha=0.3, label="total force (scaled)")
    if unknown and "contact" in s:
        contact = s["contact"][:, 0] > 0
        axes[2].fill_between(t, -np.abs(q).max(), -0.9 * np.abs(q).max(), where=contact, color="k", alpha=0.5,
                             label="slave touches the plane")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[2].legend(fontsize=8, ncol=2)
    title = ("Experiment 3 (Fig. 2.11): unknown obstacle through the slave" if unknown
             else "Experiment 2 (Fig. 2.10): known obstacle, u > 0 forbidden")
    axes[0].set_title(title)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_polar(result, path):
    """The readable version: total force against the master's bending direction."""
    s = result.signals
    q = s["master"][:, 3 * DISTAL: 3 * DISTAL + 2]
    total = s["forces"].sum(axis=1)
    moving = np.hypot(q[:, 0], q[:, 1]) > 0.1
    phi = bending_direction(q[:, 0], q[:, 1])
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="polar")
    ax.scatter(phi[moving], total[moving], s=3, c=total[moving], cmap="Reds")
    if "obstacle_direction_error_deg" in result.summary:
        true_phi = 0.0 if result.config.experiment == "unknown_obstacle" else -np.pi / 2
        ax.plot([true_phi, true_phi], [0, total.max() * 1.05], "k--", lw=1, label="true obstacle normal")
        ax.legend(loc="lower left", fontsize=8)
    ax.set_title("Felt force [N] vs. master bending direction phi", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def signals_csv(result):
    s = result.signals
    columns = {"t": result.times}
    for i in range(3):
        for k, name in enumerate("uvs"):
            columns[f"master_{name}{i + 1}"] = s["master"][:, 3 * i + k]
    for k in range(9):
        columns[f"force_{k // 3 + 1}_{k % 3 + 1}_N"] = s["forces"][:, k]
    for k in range(9):
        columns[f"hand_force_{k}"] = s["hand"][:, k]
    if "slave" in s:
        for i in range(3):
            for k, name in enumerate("uvs"):
                columns[f"slave_{name}{i + 1}"] = s["slave"][:, 3 * i + k]
        columns["watchdog"] = s["watchdog"][:, 0]
    if "contact" in s:
        columns["contact_force_N"] = s["contact"][:, 0]
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(columns)
    for row in zip(*columns.values()):
        writer.writerow([f"{x:.6g}" for x in row])
    return buffer.getvalue()


def write_replay(result, path, meshcat):
    from pydrake.geometry import Box, Rgba
    from pydrake.math import RigidTransform

    from continuum_drake.visualization import MeshcatRobotDrawer, MeshcatSegmentDrawer, save_static_html

    meshcat.Delete()
    meshcat.DeleteRecording()
    master = MeshcatRobotDrawer(meshcat, [0.012] * 3, prefix="master")
    meshcat.SetTransform("master", RigidTransform([0.0, -0.35, 0.0]))
    slave = MeshcatSegmentDrawer(meshcat, result.model, prefix="slave") if "slave_state" in result.signals else None
    if result.config.surface is not None:
        meshcat.SetObject("plane", Box(0.002, 0.5, 0.8), Rgba(0.5, 0.5, 0.9, 0.4))
        meshcat.SetTransform("plane", RigidTransform([0.001, 0.0, 0.4]))
    meshcat.StartRecording(frames_per_second=20.0, set_visualizations_while_recording=False)
    every = max(1, int(round(0.05 / (result.times[1] - result.times[0]))))
    nq = result.model.nq
    for k in range(0, len(result.times), every):
        t = float(result.times[k])
        master.draw(result.signals["master"][k].reshape(3, 3), time=t)
        if slave is not None:
            slave.draw(result.signals["slave_state"][k, :nq], time=t)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    save_static_html(meshcat, path)


def run(experiment, delay, duration, out, meshcat, svg):
    config = experiment_config(experiment, delay, duration)
    diagram, handles = build_teleoperation_diagram(config)
    if svg:
        from continuum_drake.visualization import save_diagram_svg

        save_diagram_svg(build_teleoperation_diagram(config, with_loggers=False)[0], svg)

    def progress(t):
        print(f"\r  {experiment}: {t:5.1f} / {config.duration:.1f} s simulated", end="", file=sys.stderr, flush=True)

    result = simulate_teleoperation(config, diagram, handles, progress=progress)
    print(file=sys.stderr)
    tag = experiment + (f"_delay{int(round(1000 * delay))}ms" if delay else "")
    base = os.path.join(out, tag)
    if experiment == "max_length":
        plot_max_length(result, base + "_forces.png")
    else:
        plot_obstacle(result, base + "_forces.png")
        plot_polar(result, base + "_polar.png")
    write_text_atomic(base + "_signals.csv", signals_csv(result))
    write_text_atomic(base + "_summary.json", json.dumps(result.summary, indent=2) + "\n")
    if meshcat is not None:
        write_replay(result, base + ".html", meshcat)
    return tag, result


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", choices=EXPERIMENTS + ("all",))
    parser.add_argument("--delay", type=float, default=0.0, help="one-way delay [s] (0.1: Houston-Clemson)")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds (default per experiment)")
    parser.add_argument("--out", default=os.path.join("out", "teleoperation"))
    parser.add_argument("--no-html", action="store_true")
    parser.add_argument("--svg", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "teleoperation.svg"),
                        help="block diagram path ('' to skip)")
    args = parser.parse_args(argv)
    if args.delay < 0:
        parser.error("--delay must be >= 0")
    if args.duration is not None and args.duration <= 0:
        parser.error("--duration must be > 0")
    meshcat = None
    if not args.no_html:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
    experiments = EXPERIMENTS if args.experiment == "all" else (args.experiment,)
    for k, experiment in enumerate(experiments):
        print(f"[{k + 1}/{len(experiments)}] {experiment} (one-way delay {args.delay:g} s)", file=sys.stderr, flush=True)
        svg = args.svg if experiment == "unknown_obstacle" else ""
        tag, result = run(experiment, args.delay, args.duration, args.out, meshcat, svg)
        print(f"{tag}: {result.config.duration:g} s simulated in {result.wall_time:.1f} s "
              f"({result.real_time_factor:.2f} x real time)")
        for key, value in result.summary.items():
            print(f"  {key}: {value}")
    print(f"wrote figures, CSV, summary and replay under {args.out}")


if __name__ == "__main__":
    main()
