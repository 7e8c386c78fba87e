"""Table 3.2 experiments (Ch. 3.4) and the Fig. 3.15 damping rerun on the PCC model.

For each experiment writes under out/pcc/: <slug>_joints.png (every joint angle over time,
as Figs. 3.8-3.14), <slug>_backbone.png (3D backbone snapshots), <slug>.html (Meshcat
replay) and <slug>_steady_state.csv; and prints a summary table.

    python diagrams/pcc_step_response.py [--out out/pcc] [--duration 20] [--only exp1 exp4]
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

from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.pcc_experiments import (  # noqa: E402
    DEFAULT_DURATION,
    DEFAULT_INTEGRATOR,
    FIG_3_15,
    STEP_TIME,
    TABLE_3_2,
    experiment_torques,
    run_experiment,
)
from continuum_drake.pcc_experiments import build_experiment_diagram, experiment_model  # noqa: E402
from continuum_drake.visualization import SECTION_COLORS, record_pcc_replay, save_diagram_svg  # noqa: E402

SECTION_NAMES = ("proximal", "distal")


def joint_labels(model):
    labels = [None] * model.nq
    for j in range(model.num_segments):
        labels[model.u_index[j]] = f"u{j + 1}"
        labels[model.v_index[j]] = f"v{j + 1}"
    return labels


def plot_joints(experiment, model, t, q, path):
    labels = joint_labels(model)
    fig, axes = plt.subplots(1, model.num_sections, figsize=(11, 3.6), sharey=True)
    n = model.segments_per_section
    for i, ax in enumerate(axes):
        for j in range(i * n, (i + 1) * n):
            for index, style in ((model.u_index[j], "-"), (model.v_index[j], "--")):
                ax.plot(t, q[:, index], style, label=labels[index])
        ax.axvline(STEP_TIME, color="0.7", lw=0.8)
        ax.set_title(f"{SECTION_NAMES[i]} section")
        ax.set_xlabel("time [s]")
        ax.legend(ncol=2, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("joint angle [rad]")
    fig.suptitle(f"Experiment {experiment.number}: {experiment.name}"
                 + (f" (damping x{experiment.damping_scale:g})" if experiment.damping_scale != 1 else ""))
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_backbone(experiment, model, t, q, path):
    fig = plt.figure(figsize=(4.5, 4.5))
    ax = fig.add_subplot(projection="3d")
    snapshots = [t[0], STEP_TIME + 0.3, STEP_TIME + 1.0, t[-1]]
    for k, ts in enumerate(snapshots):
        qi = q[np.argmin(np.abs(t - ts))]
        points = model.backbone_points(qi)
        alpha = 0.3 + 0.7 * k / (len(snapshots) - 1)
        n = model.segments_per_section
        for i in range(model.num_sections):
            seg = points[i * n: (i + 1) * n + 1]
            ax.plot(seg[:, 0], seg[:, 1], -seg[:, 2], "o-", color=SECTION_COLORS[i], alpha=alpha, ms=3,
                    label=f"t = {ts:.1f} s" if i == 0 else None)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("-z (up) [m]")
    half = 0.25
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_zlim(-1.8 * half, 0.2 * half)
    ax.legend(fontsize=7)
    ax.set_title(f"Experiment {experiment.number}: hanging backbone")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def steady_state_csv(model, experiment, t, q):
    tau = experiment_torques(model, experiment).value(t[-1])
    residual = model.static_residual(q[-1], tau)
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["joint", "q_final_rad", "tau_final_Nm", "static_residual_Nm"])
    for label, qi, ti, ri in zip(joint_labels(model), q[-1], tau, residual):
        writer.writerow([label, f"{qi:.9f}", f"{ti:.6f}", f"{ri:.3e}"])
    return buffer.getvalue(), np.abs(residual).max()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join("out", "pcc"))
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION, help="simulated seconds")
    parser.add_argument("--only", nargs="*", help="experiment slugs, e.g. exp1 exp5_damped")
    parser.add_argument("--no-html", action="store_true", help="skip the Meshcat replays")
    parser.add_argument("--svg", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                      "pcc_step_response.svg"),
                        help="where to write the block diagram ('' to skip)")
    args = parser.parse_args(argv)
    if not args.duration > STEP_TIME:
        parser.error(f"--duration must exceed the step time {STEP_TIME} s")

    experiments = [e for e in TABLE_3_2 + (FIG_3_15,) if not args.only or e.slug in args.only]
    if not experiments:
        parser.error(f"--only matched no experiment; choose from {[e.slug for e in TABLE_3_2 + (FIG_3_15,)]}")
    meshcat = None
    if not args.no_html:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
    os.makedirs(args.out, exist_ok=True)
    if args.svg:
        model = experiment_model(experiments[0])
        diagram, _ = build_experiment_diagram(model, experiment_torques(model, experiments[0]))
        save_diagram_svg(diagram, args.svg)
    print(f"integrator: {DEFAULT_INTEGRATOR}", file=sys.stderr)
    rows = []
    for k, experiment in enumerate(experiments):
        print(f"[{k + 1}/{len(experiments)}] {experiment.slug}: {experiment.name} ...", file=sys.stderr, flush=True)
        model, t, x, stats = run_experiment(experiment, duration=args.duration)
        q = x[:, : model.nq]
        base = os.path.join(args.out, experiment.slug)
        plot_joints(experiment, model, t, q, base + "_joints.png")
        plot_backbone(experiment, model, t, q, base + "_backbone.png")
        text, residual = steady_state_csv(model, experiment, t, q)
        write_text_atomic(base + "_steady_state.csv", text)
        if meshcat is not None:
            record_pcc_replay(meshcat, model, t, q, base + ".html")
        bends = model.section_bends(q[-1])
        rows.append((experiment.slug, experiment.name, stats["real_time_factor"], residual, bends))
    print(f"{'experiment':<12} {'name':<30} {'RTF':>6} {'|E+G-tau|':>10}  final section bends (u, v) [rad]")
    for slug, name, rtf, residual, bends in rows:
        bend_text = "  ".join(f"({u:+.3f}, {v:+.3f})" for u, v in bends)
        print(f"{slug:<12} {name:<30} {rtf:6.1f} {residual:10.1e}  {bend_text}")
    print(f"wrote {len(rows)} experiments under {args.out}")


if __name__ == "__main__":
    main()
