"""Collision-free motion planning for the OctArm (2.3.3, after Fig. 2.14), planned with OMPL on
Drake's collision checking and executed on PccPlant (``continuum_drake.experiments.planning_study``,
settings ``PlanningStudy``).

Fig. 2.14's situation (the arm bent to one side, then the other, a ball on the straight arm's
axis between) planned in section space and executed: figure.png and replay.html. Then every
planner on the same random start/goal pairs in a cluttered scene: planners.csv, planners.png and
a printed table. Writes under out/planning/ (with run.json).

    python diagrams/planning.py [--out out/planning] [--quick] [--config FILE.yaml] [--print-config]
"""

import argparse
import csv
import io
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.experiments.planning_study import (  # noqa: E402
    PlanningStudy,
    plan_figure_case,
    run_planning_study,
)
from continuum_drake.experiments.scripting import (
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.visualization import (  # noqa: E402
    offline_meshcat,
    plot_robot_3d,
    record_pcc_replay,
    set_axes_equal,
)

COLUMNS = (
    "planner",
    "pair",
    "success",
    "planning_time_ms",
    "path_length",
    "waypoints",
    "tracking_error",
    "clearance_m",
    "executed_free",
)


def draw_obstacle(ax, obstacle, color="tab:red"):
    """An obstacle on a 3D axis: a sphere's surface or a box's edges."""
    c = np.asarray(obstacle.position)
    if obstacle.shape == "sphere":
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
        r = obstacle.size[0]
        ax.plot_surface(
            c[0] + r * np.cos(u) * np.sin(v),
            c[1] + r * np.sin(u) * np.sin(v),
            c[2] + r * np.cos(v),
            color=color,
            alpha=0.35,
            linewidth=0,
        )
        return
    half = (
        np.asarray(
            obstacle.size
            if obstacle.shape == "box"
            else [obstacle.size[0]] * 2 + [obstacle.size[1]]
        )
        / 2
    )
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half + c
    for a in range(8):
        for b in range(a + 1, 8):
            if np.sum(np.abs(corners[a] - corners[b]) > 1e-12) == 1:
                ax.plot(*zip(corners[a], corners[b]), color=color, lw=1)


def plot_figure_case(scene, path, trajectory, run, filename):
    model = scene.model
    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for obstacle in scene.obstacles:
        draw_obstacle(ax, obstacle)
    samples = np.linspace(0, len(run.q) - 1, 7).astype(int)
    points = []
    for k, index in enumerate(samples):
        label = "start" if k == 0 else ("goal" if k == len(samples) - 1 else None)
        points.append(
            plot_robot_3d(
                ax,
                run.q[index],
                model=model,
                alpha=0.25 + 0.75 * (k in (0, len(samples) - 1)),
                label=label,
            )
        )
    tips = np.array([model.tip_position(q) for q in run.q])
    ax.plot(tips[:, 0], tips[:, 1], tips[:, 2], "k--", lw=1, label="executed tip path")
    set_axes_equal(ax, np.vstack(points + [tips]))
    ax.set_title(
        f"{path.planner} in section space: {len(path.waypoints)} waypoints after shortcutting"
    )
    ax.legend(loc="upper left", fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    bends = np.array([model.section_bends(q) for q in run.q])
    desired = np.array([model.section_bends(q) for q in run.q_desired])
    for i in range(model.num_sections):
        for axis, style in ((0, "-"), (1, "--")):
            (line,) = ax2.plot(
                run.times, bends[:, i, axis], style, label=f"section {i + 1} {'UV'[axis]} executed"
            )
            ax2.plot(run.times, desired[:, i, axis], ":", color=line.get_color(), lw=1)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("section bend [rad] (dotted: planned)")
    ax2.set_title(
        f"tracking error <= {run.tracking_error:.3f}, clearance >= {1e3 * run.min_clearance:.1f} mm"
    )
    ax2.legend(fontsize=7, ncol=2)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, filename, dpi=110)
    plt.close(fig)


def write_replay(scene, run, filename):
    from pydrake.geometry import Rgba

    meshcat = offline_meshcat()
    for i, obstacle in enumerate(scene.obstacles):
        from pydrake.math import RigidTransform

        meshcat.SetObject(f"pcc/obstacle{i}", obstacle.geometry(), Rgba(0.8, 0.3, 0.2, 0.6))
        meshcat.SetTransform(
            f"pcc/obstacle{i}", RigidTransform(np.asarray(obstacle.position, dtype=float))
        )
    record_pcc_replay(meshcat, scene.model, run.times, run.q, filename)


def plot_planners(summary, rows, filename):
    planners = list(summary)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    times = [
        [r["planning_time_ms"] for r in rows if r["planner"] == p and r["success"]]
        for p in planners
    ]
    axes[0].boxplot([t if t else [math.nan] for t in times], showfliers=True)
    axes[0].set_xticks(range(1, len(planners) + 1))
    axes[0].set_xticklabels(planners)
    axes[0].set_yscale("log")
    axes[0].set_ylabel("planning time [ms]")
    axes[0].set_title("per successful query")
    axes[0].grid(alpha=0.3, axis="y")
    axes[1].bar(planners, [100 * summary[p]["success_rate"] for p in planners], color="tab:blue")
    axes[1].set_ylabel("success rate [%]")
    axes[1].set_ylim(0, 105)
    axes[1].set_title("queries solved within the time limit")
    fig.suptitle("3-section OctArm in the cluttered scene, the same random start/goal pairs")
    fig.tight_layout()
    save_figure_atomic(fig, filename, dpi=110)
    plt.close(fig)


def rows_csv(rows):
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buffer.getvalue()


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "planning"))
    args = parser.parse_args(argv)
    try:
        study = settings_from(args, PlanningStudy, PlanningStudy.quick_study)
    except ValueError as error:
        parser.error(str(error))
    os.makedirs(args.out, exist_ok=True)
    print("planning Fig. 2.14's case ...", file=sys.stderr, flush=True)
    scene, path, trajectory, run = plan_figure_case(study)
    plot_figure_case(scene, path, trajectory, run, os.path.join(args.out, "figure.png"))
    write_replay(scene, run, os.path.join(args.out, "replay.html"))
    rows, summary = run_planning_study(
        study, progress=lambda line: print(f"  {line}", file=sys.stderr, flush=True)
    )
    write_text_atomic(os.path.join(args.out, "planners.csv"), rows_csv(rows))
    plot_planners(summary, rows, os.path.join(args.out, "planners.png"))
    finish_run(args.out, study.quick, argv if argv is not None else sys.argv[1:], study)
    print(
        f"Fig. 2.14 case: {path.planner} {1e3 * path.planning_time:.1f} ms, {len(path.waypoints)} "
        f"waypoints, executed in {trajectory.end_time():.2f} s, tracking error "
        f"{run.tracking_error:.3f}, clearance {1e3 * run.min_clearance:.1f} mm, collision free: "
        f"{run.collision_free}"
    )
    print(
        f"{'planner':<11} {'success':>8} {'median time [ms]':>17} {'median length':>14} "
        f"{'max tracking':>13} {'min clearance [mm]':>19} {'executed free':>14}"
    )
    for planner, s in summary.items():
        print(
            f"{planner:<11} {100 * s['success_rate']:7.0f}% {s['median_planning_time_ms']:17.1f} "
            f"{s['median_path_length']:14.2f} {s['max_tracking_error']:13.3f} "
            f"{1e3 * s['min_clearance_m']:19.1f} {str(s['executions_free']):>14}"
        )
    print(f"wrote {args.out}/figure.png, replay.html, planners.csv, planners.png")


if __name__ == "__main__":
    main()
