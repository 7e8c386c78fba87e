"""Contact along the whole body (docs/contact.md): the Tendril pressed into a wall and curled
round a cylinder, with ``contact.BodyContact`` (a capsule per link, Drake's signed-distance
queries) on its external forces; the OctArm's static wrap against MuJoCo; the OctArm's
whole-arm grasp, held against gravity and pulled until it slips; 2.4's unfelt proximal contact
through the direct and model-mediated channels, and with the proximal model.

    python diagrams/contact.py [--quick] [--config FILE.yaml] [--out DIR] [--bag DIR]

Writes out/contact/contact_shapes.png (the final shapes, obstacles and contact forces),
contact_forces.png (the total normal force over time), contact_wrap_mujoco.png (the wrap in
both engines), contact_grasp.png (the grasp and its slip), contact_proximal.png (2.4's
proximal contact: what the operator feels through each channel), results.json and run.json.
"""

import argparse
import json
import os
import sys

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from continuum_drake.experiments.contact import (  # noqa: E402
    ContactDemo,
    contact_demo,
    run_grasp,
    wrap_equilibrium_vs_mujoco,
)
from continuum_drake.experiments.proximal_contact import run_proximal_contact  # noqa: E402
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


def draw_body(ax, backbone, radii, label):
    """The backbone and, as circles at its points, the arm's thickness."""
    ax.plot(backbone[:, 0], backbone[:, 2], ".-", color="tab:blue", label=label)
    for point, r in zip(backbone, [radii[0], *radii]):
        ax.add_patch(plt.Circle((point[0], point[2]), r, color="tab:blue", alpha=0.15, lw=0))


def plot_wrap(wrap, path):
    fig, ax = plt.subplots(figsize=(5, 6))
    for obstacle in wrap["scene"].obstacles:
        draw_obstacle(ax, obstacle)
    draw_body(ax, wrap["backbone_drake"], wrap["model"].segment_radius, "Drake at rest")
    b = wrap["backbone_mujoco"]
    ax.plot(b[:, 0], b[:, 2], "--.", color="tab:orange", lw=1.5, label="MuJoCo at rest")
    ax.set_aspect("equal")
    ax.set_xlabel("x (base frame) [m]")
    ax.set_ylabel("z (base frame) [m]")
    ax.set_title(
        f"OctArm 3 x 4 wrapped round a cylinder\nlargest joint difference "
        f"{wrap['error_rad']:.1e} rad"
    )
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def plot_grasp(grasp, path):
    fig, (shape, slip) = plt.subplots(1, 2, figsize=(11, 4.5))
    for obstacle in grasp["scene"].obstacles:
        draw_obstacle(shape, obstacle)
    draw_body(shape, grasp["backbone"], grasp["radii"], "OctArm at the pull's start")
    shape.set_aspect("equal")
    shape.set_xlabel("x (base frame) [m]")
    shape.set_ylabel("z (base frame) [m]")
    shape.set_title(f"the grasp: a {200 * grasp['radius']:.0f} cm cylinder, axis vertical")
    shape.legend(fontsize=8, loc="upper left")
    shape.grid(alpha=0.3)
    t = grasp["times"]
    slip.plot(t, grasp["normal_force"], color="tab:orange", label="sum of normal forces")
    slip.plot(
        t,
        grasp["pull"] + grasp["weight_N"] * (t >= grasp["release_time"]),
        color="tab:green",
        label="weight + pull",
    )
    slip.axhline(
        grasp["closed_form_N"], color="tab:red", ls="--", label="static wrap's bound mu sum N"
    )
    if grasp["slip_time"] is not None:
        slip.axvline(grasp["slip_time"], color="k", ls=":", label="slip")
    slip.set_xlabel("time [s]")
    slip.set_ylabel("force [N]")
    slip.set_ylim(0.0, 1.5 * float(np.max(grasp["normal_force"][t > 1.5])))
    descent = slip.twinx()
    descent.plot(t, 1000 * -grasp["displacement"], color="tab:blue", label="object's descent")
    descent.set_ylabel("object's descent [mm]")
    descent.set_ylim(0.0, 100.0)
    lines = slip.get_legend_handles_labels()
    more = descent.get_legend_handles_labels()
    slip.legend(lines[0] + more[0], lines[1] + more[1], fontsize=7, loc="upper left")
    slip.set_title("released at 3 s, held against gravity, pulled until it slips")
    slip.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


PROXIMAL_TITLES = {
    "direct": "direct channel",
    "model_mediated": "model-mediated (distal half-plane)",
    "proximal_model": "model-mediated with the proximal model",
}


def plot_proximal(runs, path):
    fig, axes = plt.subplots(len(runs), 1, figsize=(8, 2.6 * len(runs)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (case, run) in zip(axes, runs.items()):
        t = run["times"]
        ax.plot(t, run["proximal_deflection"], color="tab:blue", label="slave's proximal error")
        ax.set_ylabel("proximal error [rad]")
        felt = ax.twinx()
        felt.plot(t, run["felt_proximal"], color="tab:orange", label="felt, proximal cables")
        felt.plot(t, run["felt_distal"] / 50, color="tab:red", label="felt, distal cables / 50")
        felt.set_ylabel("felt force [N]")
        top = max(0.25, float(run["felt_proximal"].max()), float(run["felt_distal"].max()) / 50)
        felt.set_ylim(0.0, 1.1 * top)
        lines, labels = ax.get_legend_handles_labels()
        more, more_labels = felt.get_legend_handles_labels()
        ax.legend(lines + more, labels + more_labels, fontsize=7, loc="upper left")
        ax.set_title(PROXIMAL_TITLES[case], fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s] (the operator presses the distal section into the box)")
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
    if "wrap_vs_mujoco" in demo.studies:
        print("contact: the OctArm's static wrap, Drake and MuJoCo", file=sys.stderr)
        wrap = wrap_equilibrium_vs_mujoco()
        results["wrap_vs_mujoco"] = {
            key: wrap[key]
            for key in (
                "error_rad",
                "residual",
                "contacts_drake",
                "contacts_mujoco",
                "forces_drake",
            )
        }
        plot_wrap(wrap, os.path.join(args.out, "contact_wrap_mujoco.png"))
    if "grasp" in demo.studies:
        print("contact: the OctArm's whole-arm grasp and its slip", file=sys.stderr)
        grasp = run_grasp(demo.grasp)
        results["grasp"] = {
            key: grasp[key]
            for key in (
                "holding_force_N",
                "closed_form_N",
                "weight_N",
                "radius",
                "slip_time",
                "normal_force_held",
                "static_normal_force",
                "held_against_gravity",
                "hold_displacement",
                "real_time_factor",
            )
        }
        if grasp["holding_force_N"] is not None:
            results["grasp"]["ratio_to_closed_form"] = (
                grasp["holding_force_N"] / grasp["closed_form_N"]
            )
        plot_grasp(grasp, os.path.join(args.out, "contact_grasp.png"))
    if "proximal_contact" in demo.studies:
        proximal = {}
        for case in demo.proximal.cases:
            print(f"contact: 2.4's proximal contact, {case}", file=sys.stderr)
            proximal[case] = run_proximal_contact(case, demo.proximal)
        results["proximal_contact"] = {
            case: {key: value for key, value in run.items() if not isinstance(value, np.ndarray)}
            for case, run in proximal.items()
        }
        plot_proximal(proximal, os.path.join(args.out, "contact_proximal.png"))
    text = json.dumps(results, indent=1) + "\n"
    write_text_atomic(os.path.join(args.out, "results.json"), text)
    print(text)
    finish_run(args.out, demo.quick, argv, demo)
    return results


if __name__ == "__main__":
    main()
