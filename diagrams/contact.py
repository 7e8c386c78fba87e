"""Contact along the whole body (docs/contact.md): the Tendril pressed into a wall and curled
round a cylinder, with ``contact.BodyContact`` (a capsule per link, Drake's signed-distance
queries) on its external forces.

    python diagrams/contact.py [--quick] [--config FILE.yaml] [--out DIR] [--bag DIR]

Writes out/contact/contact_shapes.png (the final shapes, obstacles and contact forces),
contact_forces.png (the total normal force over time), results.json and run.json.
"""

import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from continuum_drake.experiments.contact import ContactDemo, contact_demo  # noqa: E402
from continuum_drake.experiments.scripting import (  # noqa: E402
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402


def draw_obstacle(ax, obstacle):
    x, _, z = obstacle.position
    if obstacle.shape == "box":
        w, _, h = obstacle.size
        ax.add_patch(plt.Rectangle((x - w / 2, z - h / 2), w, h, color="0.8", label=obstacle.name))
    elif obstacle.shape == "cylinder":
        ax.add_patch(plt.Circle((x, z), obstacle.size[0], color="0.8", label=obstacle.name))


def plot_shapes(runs, path):
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 6), squeeze=False)
    for ax, (name, run) in zip(axes[0], runs.items()):
        for obstacle in run["scene"].obstacles:
            draw_obstacle(ax, obstacle)
        b = run["backbone"]
        ax.plot(b[:, 0], b[:, 2], "-", color="tab:blue", lw=2 + 200 * run["radius"], alpha=0.5)
        ax.plot(b[:, 0], b[:, 2], ".-", color="tab:blue", lw=1, label="backbone")
        scale = 0.2 / max(run["max_force_N"], 1e-9)
        for k, c in enumerate(run["contacts"]):
            ax.annotate(
                "",
                xy=(c.point[0] + scale * c.force[0], c.point[2] + scale * c.force[2]),
                xytext=(c.point[0], c.point[2]),
                arrowprops=dict(arrowstyle="->", color="tab:red"),
            )
        ax.plot(
            [], [], "-", color="tab:red", label=f"contact force ({run['max_force_N']:.2f} N max)"
        )
        ax.set_aspect("equal")
        ax.set_xlabel("x (base frame) [m]")
        ax.set_ylabel("z (base frame) [m]")
        ax.set_title(f"{name}: final shape, {len(run['contacts'])} contacts")
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def plot_forces(runs, path):
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, run in runs.items():
        ax.plot(run["times"], run["total_force"], label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("total normal contact force [N]")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "contact"))
    args = parser.parse_args(argv)
    demo = settings_from(args, ContactDemo, ContactDemo.quick_demo)
    os.makedirs(args.out, exist_ok=True)
    runs, results = {}, {}
    for name in demo.scenes:
        print(f"contact: the Tendril against the {name} ({demo.duration:g} s)", file=sys.stderr)
        run = contact_demo(name, demo)
        runs[name] = run
        results[name] = {
            key: run[key]
            for key in ("max_force_N", "final_speed", "static_residual", "real_time_factor")
        }
        results[name]["contacts"] = len(run["contacts"])
        results[name]["final_total_force_N"] = float(run["total_force"][-1])
    plot_shapes(runs, os.path.join(args.out, "contact_shapes.png"))
    plot_forces(runs, os.path.join(args.out, "contact_forces.png"))
    text = json.dumps(results, indent=1) + "\n"
    write_text_atomic(os.path.join(args.out, "results.json"), text)
    print(text)
    finish_run(args.out, demo.quick, argv, demo)
    return results


if __name__ == "__main__":
    main()
