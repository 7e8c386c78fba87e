"""KMF tracking on the OctArm (4.2.5, Figs. 4.9-4.13): mappings x paths x seeds, leak fault.

    python diagrams/kmf_tracking.py [--quick] [--seeds 5] [--out out/kmf]

Writes out/kmf/<mapping>_<path>.png (path with the 2 cm regions and the tip, tip over time),
results.csv (goals reached, time after the first goal, explorations, error at the goals, per
run) and prints a table with mean and spread over seeds.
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

from continuum_drake.kmf import KmfParams  # noqa: E402
from continuum_drake.kmf_experiments import lemniscate_path, line_path, run_kmf  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402

LEAK = 1.0e5
"""Pressure lost by the distal section's muscle 1 in the leak case [Pa] (chosen)."""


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
    axes[1].step(run.times, run.goal_index / len(g) * 0.2 - 0.9, label="goal index (scaled)", color="0.5")
    axes[1].set_xlabel("time [s]")
    axes[1].set_ylabel("tip (camera frame) [m]")
    axes[1].legend(fontsize=8)
    s = run.summary
    after = "-" if s["time_after_first_goal_s"] is None else f"{s['time_after_first_goal_s']:.0f}"
    fig.suptitle(f"KMF {run.mapping}: {s['goals_reached']}/{s['goals']} goals, "
                 f"{after} s after the first, {s['explorations']} explorations")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def summary_table(rows):
    """Markdown table over seeds per case: goals reached, time after the first goal, explorations,
    mean error at the goals (mean +- standard deviation over the seeds; times of completed runs)."""
    lines = ["| case | seeds | goals reached | time after 1st goal [s] | explorations | error at goals [cm] |",
             "|---|---|---|---|---|---|"]
    cases = list(dict.fromkeys((r["mapping"], r["path"], float(r["leak_Pa"])) for r in rows))
    for mapping, path, leak in cases:
        sel = [r for r in rows if (r["mapping"], r["path"], float(r["leak_Pa"])) == (mapping, path, leak)]
        times = [float(r["time_after_first_goal_s"]) for r in sel if r["time_after_first_goal_s"] not in (None, "", "None")]
        errors = [100 * float(r["mean_error_at_goal_m"]) for r in sel if r["mean_error_at_goal_m"] not in (None, "", "None")]
        reached = [int(r["goals_reached"]) for r in sel]
        name = f"{mapping} {path}" + (f" leak {leak / 1e6:g} MPa" if leak else "")
        time_text = f"{np.mean(times):.0f} +- {np.std(times):.0f} (max {max(times):.0f})" if times else "-"
        error_text = f"{np.mean(errors):.2f} +- {np.std(errors):.2f}" if errors else "-"
        explorations = [float(r["explorations"]) for r in sel]
        lines.append(f"| {name} | {len(sel)} | {min(reached)}-{max(reached)} of {sel[0]['goals']} | {time_text} | "
                     f"{np.mean(explorations):.0f} +- {np.std(explorations):.0f} | {error_text} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join("out", "kmf"))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="one seed, 3 DoF line (first 5 goals) only")
    parser.add_argument("--duration", type=float, default=600.0, help="simulated seconds per line run at most")
    parser.add_argument("--lemniscate-duration", type=float, default=1200.0,
                        help="simulated seconds per lemniscate run at most (19 goals; 6 DoF needs about 850 s)")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be >= 1")
    paths = {"line": line_path(), "lemniscate": lemniscate_path()}
    if args.quick:
        cases = [("3dof", "line", 0.0)]
        paths["line"] = paths["line"][:5]
        seeds = [0]
    else:
        cases = [(m, p, 0.0) for m in ("3dof", "4dof", "6dof") for p in ("line", "lemniscate")]
        cases.append(("3dof", "line", LEAK))
        seeds = list(range(args.seeds))
    rows = []
    total = len(cases) * len(seeds)
    for c, (mapping, path, leak) in enumerate(cases):
        for s, seed in enumerate(seeds):
            label = f"{mapping} {path}" + (" leak" if leak else "") + f" seed {seed}"
            print(f"[{c * len(seeds) + s + 1}/{total}] {label}", file=sys.stderr, flush=True)
            duration = args.lemniscate_duration if path == "lemniscate" else args.duration
            run = run_kmf(mapping, paths[path], duration, KmfParams(seed=seed), leak)
            rows.append({"mapping": mapping, "path": path, "leak_Pa": leak, "seed": seed, **run.summary})
            if seed == 0:
                plot_run(run, os.path.join(args.out, f"{mapping}_{path}{'_leak' if leak else ''}.png"))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(os.path.join(args.out, "results.csv"), buffer.getvalue())
    table = summary_table(rows)
    write_text_atomic(os.path.join(args.out, "results.md"), table)
    print(table, end="")
    print(f"wrote {args.out}/results.csv, results.md and figures")


if __name__ == "__main__":
    main()
