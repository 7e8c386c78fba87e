"""Bilateral teleoperation experiments of 2.2.9 (Figs. 2.9-2.11) on the Fig. 2.7 diagram.

    python diagrams/teleoperation.py unknown_obstacle --delay 0.1
    python diagrams/teleoperation.py max_length | known_obstacle | unknown_obstacle | all
    python diagrams/teleoperation.py unknown_obstacle --print-config > run.yaml
    python diagrams/teleoperation.py --config run.yaml

Writes under out/teleoperation/: <experiment>[_delay<ms>]_*.png, a CSV of the logged signals,
a summary JSON, a Meshcat replay (master left, slave right; open the .html file), the block
diagram teleoperation.svg and run.json (provenance and the configuration of every run); prints
the summary. ``--config`` takes a ``TeleopConfig`` YAML file (what ``--print-config`` writes).
``--bag DIR`` records each run as a rosbag2 folder (MCAP); ``--foxglove PORT`` serves the same
topics live to Foxglove (docs/data.md).
"""

import argparse
import csv
import io
import json
import os
import sys
from dataclasses import replace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.config_io import load_config, save_config  # noqa: E402
from continuum_drake.data.recorder import RecordingConfig  # noqa: E402
from continuum_drake.experiments.provenance import write_run_record  # noqa: E402
from continuum_drake.experiments.teleoperation import (  # noqa: E402
    DISTAL,
    EXPERIMENTS,
    bending_direction,
    experiment_config,
    inferred_obstacle_direction,
    run_config,
    true_obstacle_direction,
)
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.simulation import ProgressPrinter  # noqa: E402
from continuum_drake.teleop import MakeTeleoperation, TeleopConfig  # noqa: E402
from continuum_drake.tools.report import read_run_record  # noqa: E402
from continuum_drake.visualization import offline_meshcat  # noqa: E402

CABLE_COLORS = ("tab:blue", "tab:orange", "tab:green")
SECTION_STYLES = (":", "--", "-")
QUICK_DURATION = 6.0
"""Simulated seconds of every run with --quick [s]."""


def plot_max_length(result, path):
    t, s = result.times, result.signals
    l_max = result.config.impedance.l_max[DISTAL]
    lengths = s["master_cable_lengths"][:, 3 * DISTAL : 3 * DISTAL + 3]
    forces = s["cable_forces"][:, 3 * DISTAL : 3 * DISTAL + 3]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    first = t[np.argmax(lengths.max(axis=1) > l_max)] if np.any(lengths > l_max) else None
    for k in range(3):
        axes[0].plot(t, 100 * lengths[:, k], color=CABLE_COLORS[k], label=f"cable {k + 1}")
        axes[1].plot(t, forces[:, k], color=CABLE_COLORS[k], label=f"cable {k + 1}")
    axes[0].axhline(100 * l_max, color="k", lw=0.8, ls=":", label="l_max")
    axes[1].axhline(3.0, color="0.6", lw=0.8, label="3 N")
    for ax in axes:
        if first is not None:
            ax.axvline(first, color="k", ls="--", lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("distal cable length [cm]")
    axes[1].set_ylabel("cable force [N]")
    axes[1].set_xlabel("time [s]")
    axes[0].set_title("Experiment 1 (Fig. 2.9): maximum length enforcement, l_max = 13 cm")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_obstacle(result, path):
    t, s = result.times, result.signals
    q = s["master_configuration"][:, 3 * DISTAL : 3 * DISTAL + 2]
    forces = s["cable_forces"]
    unknown = result.config.experiment == "unknown_obstacle"
    fig, axes = plt.subplots(3, 1, figsize=(9, 8.5), sharex=True)
    axes[0].plot(t, q[:, 0], label="u (master distal)")
    axes[0].plot(t, q[:, 1], label="v (master distal)")
    axes[0].set_ylabel("bend [rad]")
    sections = range(3) if unknown else (DISTAL,)
    for section in sections:
        for cable in range(3):
            axes[1].plot(
                t,
                forces[:, 3 * section + cable],
                color=CABLE_COLORS[cable],
                ls=SECTION_STYLES[section],
                lw=1.2 if section == DISTAL else 0.8,
                label=f"section {section + 1}, cable {cable + 1}",
            )
    axes[1].set_ylabel("cable force [N]")
    axes[1].legend(
        fontsize=7, ncol=3, title="colour: cable; line: section (solid = distal)", title_fontsize=7
    )
    # Combined plot (Fig. 2.11c): motion with the total force on its own axis.
    total = forces.sum(axis=1)
    axes[2].plot(t, q[:, 0], label="u")
    axes[2].plot(t, q[:, 1], label="v")
    axes[2].set_ylabel("bend [rad]")
    force_axis = axes[2].twinx()
    force_axis.fill_between(t, 0, total, color="tab:red", alpha=0.3, label="total cable force")
    force_axis.set_ylabel("total cable force [N]", color="tab:red")
    force_axis.set_ylim(0, max(total.max(), 1e-3) * 1.1)
    if unknown and "contact_force" in s:
        contact = s["contact_force"][:, 0] > 0
        bound = np.abs(q).max()
        axes[2].fill_between(
            t,
            -bound,
            -0.9 * bound,
            where=contact,
            color="k",
            alpha=0.5,
            label="slave touches the plane",
        )
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    handles = axes[2].get_legend_handles_labels()[0] + force_axis.get_legend_handles_labels()[0]
    axes[2].legend(handles=handles, fontsize=8, ncol=2, loc="upper right")
    title = (
        "Experiment 3 (Fig. 2.11): unknown obstacle through the slave"
        if unknown
        else "Experiment 2 (Fig. 2.10): known obstacle, u > 0 forbidden"
    )
    axes[0].set_title(title)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_polar(result, path):
    """The readable version: total force against the master's bending direction."""
    s = result.signals
    q = s["master_configuration"][:, 3 * DISTAL : 3 * DISTAL + 2]
    total = s["cable_forces"].sum(axis=1)
    moving = np.hypot(q[:, 0], q[:, 1]) > 0.1
    phi = bending_direction(q[:, 0], q[:, 1])
    fig = plt.figure(figsize=(5.2, 5.2))
    ax = fig.add_subplot(projection="polar")
    points = ax.scatter(phi[moving], total[moving], s=3, c=total[moving], cmap="Reds")
    reach = max(total.max(), 1e-3) * 1.05
    if "obstacle_direction_error_deg" in result.summary:
        for (u, v), style, label in (
            (true_obstacle_direction(result.config.experiment), "k--", "true obstacle normal"),
            (inferred_obstacle_direction(result), "b-", "inferred from the felt force"),
        ):
            direction = bending_direction(u, v)
            ax.plot([direction, direction], [0, reach], style, lw=1.2, label=label)
        ax.legend(loc="lower left", fontsize=8, bbox_to_anchor=(-0.1, -0.15))
    fig.colorbar(points, ax=ax, shrink=0.6, pad=0.1, label="total cable force [N]")
    ax.set_title("Felt force [N] (radius) vs master bending direction phi", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def signals_csv(result):
    s = result.signals
    columns = {"t": result.times}
    for i in range(3):
        for k, name in enumerate("uvs"):
            columns[f"master_{name}{i + 1}"] = s["master_configuration"][:, 3 * i + k]
    for k in range(9):
        columns[f"force_{k // 3 + 1}_{k % 3 + 1}_N"] = s["cable_forces"][:, k]
    for k in range(9):
        columns[f"hand_force_{k}"] = s["hand_force"][:, k]
    if "slave_section_bends" in s:
        for i in range(3):
            for k, name in enumerate("uvs"):
                columns[f"slave_{name}{i + 1}"] = s["slave_section_bends"][:, 3 * i + k]
        columns["watchdog"] = s["watchdog"][:, 0]
    if "contact_force" in s:
        columns["contact_force_N"] = s["contact_force"][:, 0]
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(columns)
    for row in zip(*columns.values()):
        writer.writerow([f"{x:.6g}" for x in row])
    return buffer.getvalue()


def write_replay(result, path, meshcat):
    from pydrake.geometry import Box, Rgba
    from pydrake.math import RigidTransform

    from continuum_drake.visualization import (
        MeshcatContactDrawer,
        MeshcatRobotDrawer,
        MeshcatSegmentDrawer,
        save_static_html,
    )

    meshcat.Delete()
    meshcat.DeleteRecording()
    master = MeshcatRobotDrawer(meshcat, [0.012] * 3, prefix="master")
    meshcat.SetTransform("master", RigidTransform([0.0, -0.35, 0.0]))
    slave = (
        MeshcatSegmentDrawer(meshcat, result.model, prefix="slave")
        if "slave_state" in result.signals
        else None
    )
    if result.config.surface is not None:
        meshcat.SetObject("plane", Box(0.002, 0.5, 0.8), Rgba(0.5, 0.5, 0.9, 0.4))
        meshcat.SetTransform("plane", RigidTransform([0.001, 0.0, 0.4]))
    contacts = (
        MeshcatContactDrawer(meshcat, result.config.body_contact, prefix="slave/contact")
        if result.config.body_contact is not None and "contact_points" in result.signals
        else None
    )
    meshcat.StartRecording(frames_per_second=20.0, set_visualizations_while_recording=False)
    every = max(1, int(round(0.05 / (result.times[1] - result.times[0]))))
    nq = result.model.nq
    for k in range(0, len(result.times), every):
        t = float(result.times[k])
        master.draw(result.signals["master_configuration"][k].reshape(3, 3), time=t)
        if slave is not None:
            slave.draw(result.signals["slave_state"][k, :nq], time=t)
        if contacts is not None:
            contacts.draw(
                result.signals["contact_points"][k],
                result.signals["contact_forces"][k],
                result.signals["contact_count"][k, 0],
                time=t,
            )
    meshcat.StopRecording()
    meshcat.PublishRecording()
    save_static_html(meshcat, path)


def tag(config):
    """File-name stem of a run: the experiment and the one-way delay."""
    delay = config.master_to_slave.delay
    return config.experiment + (f"_delay{int(round(1000 * delay))}ms" if delay else "")


def run(config, out, meshcat, svg):
    """Run one config, write its figures, CSV, summary (and replay, block diagram); returns the
    result."""
    if svg:
        from continuum_drake.visualization import save_diagram_svg

        save_diagram_svg(MakeTeleoperation(config), svg)
    result = run_config(config, progress=ProgressPrinter(config.experiment))
    base = os.path.join(out, tag(config))
    if config.experiment == "max_length":
        plot_max_length(result, base + "_forces.png")
    elif config.experiment in EXPERIMENTS:
        plot_obstacle(result, base + "_forces.png")
        plot_polar(result, base + "_polar.png")
    write_text_atomic(base + "_signals.csv", signals_csv(result))
    write_text_atomic(base + "_summary.json", json.dumps(result.summary, indent=2) + "\n")
    if meshcat is not None:
        write_replay(result, base + ".html", meshcat)
    return result


def format_value(value):
    """A summary value for reading: 3 significant digits."""
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, list):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


def is_quick(config, quick):
    """A run is a check run (no verdict in the report) with --quick, or when it is shorter than
    its experiment."""
    return quick or (
        config.experiment in EXPERIMENTS
        and config.duration < experiment_config(config.experiment).duration
    )


def record_runs(out, configs, quick, argv):
    """run.json of the directory: every run written there (by tag; a new run of a tag replaces
    the old one), each with its quick flag and TeleopConfig; quick when any run is."""
    runs = {}
    previous = read_run_record(out)
    if previous is not None and isinstance(previous.get("config"), dict):
        runs = {k: v for k, v in previous["config"].items() if isinstance(v, dict) and "quick" in v}
    for config in configs:
        runs[tag(config)] = {
            "quick": is_quick(config, quick),
            "argv": argv,
            "config": save_config(config),
        }
    write_run_record(out, any(r["quick"] for r in runs.values()), argv, runs)


def configs_from(args, parser):
    if args.config:
        if args.experiment is not None:
            parser.error("give either an experiment or --config, not both")
        return [load_config(TeleopConfig, filename=args.config)]
    if args.experiment is None:
        parser.error("give an experiment or --config FILE.yaml")
    duration = QUICK_DURATION if args.quick and args.duration is None else args.duration
    experiments = EXPERIMENTS if args.experiment == "all" else (args.experiment,)
    return [experiment_config(e, args.delay, duration) for e in experiments]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", nargs="?", choices=EXPERIMENTS + ("all",))
    parser.add_argument(
        "--delay", type=float, default=0.0, help="one-way delay [s] (0.1: Houston-Clemson)"
    )
    parser.add_argument(
        "--duration", type=float, default=None, help="simulated seconds (default per experiment)"
    )
    parser.add_argument(
        "--config",
        metavar="FILE.yaml",
        help="one run's TeleopConfig (write one with --print-config)",
    )
    parser.add_argument(
        "--print-config", action="store_true", help="print the run's TeleopConfig as YAML and exit"
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"{QUICK_DURATION:g} s runs (marked quick)"
    )
    parser.add_argument("--out", default=os.path.join("out", "teleoperation"))
    parser.add_argument("--no-html", action="store_true", help="skip the Meshcat replay")
    parser.add_argument(
        "--bag",
        metavar="DIR",
        help="record a rosbag2 folder (MCAP) of the run, DIR/<run> with 'all' (docs/data.md)",
    )
    parser.add_argument(
        "--foxglove",
        metavar="PORT",
        type=int,
        help="serve the recorded topics live to Foxglove (ws://127.0.0.1:PORT; docs/data.md)",
    )
    parser.add_argument(
        "--svg", default=None, help="block diagram path (default OUT/teleoperation.svg; '' to skip)"
    )
    args = parser.parse_args(argv)
    if args.delay < 0:
        parser.error("--delay must be >= 0")
    if args.duration is not None and args.duration <= 0:
        parser.error("--duration must be > 0")
    configs = configs_from(args, parser)
    if args.bag or args.foxglove is not None:
        if args.foxglove is not None and len(configs) > 1:
            parser.error("--foxglove serves one run, not 'all'")

        def recording(c):
            directory = None
            if args.bag:
                directory = args.bag if len(configs) == 1 else os.path.join(args.bag, tag(c))
            return RecordingConfig(directory, args.foxglove)

        configs = [replace(c, recording=recording(c)) for c in configs]
    if args.print_config:
        if len(configs) != 1:
            parser.error("--print-config needs one experiment, not 'all'")
        sys.stdout.write(save_config(configs[0]))
        return None
    meshcat = None if args.no_html else offline_meshcat()
    svg = os.path.join(args.out, "teleoperation.svg") if args.svg is None else args.svg
    results = []
    for k, config in enumerate(configs):
        print(
            f"[{k + 1}/{len(configs)}] {config.experiment} (one-way delay "
            f"{config.master_to_slave.delay:g} s, {config.duration:g} s simulated)",
            file=sys.stderr,
            flush=True,
        )
        result = run(
            config,
            args.out,
            meshcat,
            svg if config.experiment == "unknown_obstacle" or len(configs) == 1 else "",
        )
        results.append(result)
        print(
            f"{tag(config)}: {config.duration:g} s simulated in {result.wall_time:.1f} s "
            f"({result.real_time_factor:.2f} x real time)"
        )
        for key, value in result.summary.items():
            print(f"  {key}: {format_value(value)}")
        if meshcat is not None:
            print(f"  replay: {os.path.join(args.out, tag(config) + '.html')} (open in a browser)")
    record_runs(args.out, configs, args.quick, argv if argv is not None else sys.argv[1:])
    print(
        f"wrote figures, CSV, summaries{', replays' if meshcat else ''} and run.json "
        f"under {args.out}"
    )
    return results


if __name__ == "__main__":
    main()
