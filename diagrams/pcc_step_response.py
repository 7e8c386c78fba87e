"""Table 3.2 experiments (Ch. 3.4) and the Fig. 3.15 damping rerun on the PCC model.

The runs are ``continuum_drake.experiments.pcc_steps.run_pcc_step_study`` (settings
``PccStepStudy``). For each experiment writes under out/pcc/: <slug>_joints.png (every joint
angle over time, as Figs. 3.8-3.14), <slug>_backbone.png (3D backbone snapshots), <slug>.html
(Meshcat replay) and <slug>_steady_state.csv; also pcc_step_response.svg (the block diagram) and
run.json; and prints a summary table.

    python diagrams/pcc_step_response.py [--out out/pcc] [--quick] [--config FILE.yaml]
        [--print-config] [--duration 20] [--only exp1 exp4] [--no-html] [--svg PATH]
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

from continuum_drake.config_io import save_config  # noqa: E402
from continuum_drake.experiments.pcc_steps import (  # noqa: E402
    STEP_TIME,
    PccStepStudy,
    joint_labels,
    run_pcc_step_study,
    study_diagram,
)
from continuum_drake.experiments.scripting import (
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.simulation import ProgressPrinter  # noqa: E402
from continuum_drake.validation import validate_config  # noqa: E402
from continuum_drake.visualization import SECTION_COLORS, offline_meshcat, record_pcc_replay  # noqa: E402

SECTION_NAMES = ("proximal", "distal")


def plot_joints(experiment, model, t, q, path):
    labels = joint_labels(model)
    fig, axes = plt.subplots(1, model.num_sections, figsize=(11, 3.6), sharey=True)
    n = model.segments_per_section
    for i, ax in enumerate(axes):
        for j in range(i * n, (i + 1) * n):
            for index, style in ((model.u_index[j], "-"), (model.v_index[j], "--")):
                ax.plot(t, q[:, index], style, label=labels[index])
        ax.axvline(STEP_TIME, color="0.7", lw=0.8, label=f"step ({STEP_TIME:g} s)")
        ax.set_title(f"{SECTION_NAMES[i]} section")
        ax.set_xlabel("time [s]")
        ax.legend(ncol=2, fontsize=8, title="joint (-: u, --: v)", title_fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("joint angle [rad]")
    fig.suptitle(
        f"Experiment {experiment.number}: {experiment.name}"
        + (f" (damping x{experiment.damping_scale:g})" if experiment.damping_scale != 1 else "")
    )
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
            seg = points[i * n : (i + 1) * n + 1]
            ax.plot(
                seg[:, 0],
                seg[:, 1],
                -seg[:, 2],
                "o-",
                color=SECTION_COLORS[i],
                alpha=alpha,
                ms=3,
                label=f"t = {ts:.1f} s" if i == 0 else None,
            )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("-z (up) [m]")
    half = 0.25
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_zlim(-1.8 * half, 0.2 * half)
    ax.legend(fontsize=7, title="snapshot", title_fontsize=7)
    ax.set_title(f"Experiment {experiment.number}: hanging backbone")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def steady_state_csv(run):
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["joint", "q_final_rad", "tau_final_Nm", "static_residual_Nm"])
    for label, qi, ti, ri in zip(
        joint_labels(run.model), run.q[-1], run.tau_final, run.static_residual
    ):
        writer.writerow([label, f"{qi:.9f}", f"{ti:.6f}", f"{ri:.3e}"])
    return buffer.getvalue()


def select_settings(parser, args):
    """``settings_from`` with ``--only`` and ``--duration`` applied on top (and then printed by
    ``--print-config``); a bad value is a parser error naming the field."""
    print_config, args.print_config = args.print_config, False
    try:
        settings = settings_from(args, PccStepStudy, PccStepStudy.quick_study)
        if args.only is not None:
            settings.experiments = list(args.only)
        if args.duration is not None:
            settings.duration = args.duration
        validate_config(settings)
    except ValueError as error:
        parser.error(str(error))
    if print_config:
        sys.stdout.write(save_config(settings))
        raise SystemExit(0)
    return settings


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "pcc"))
    parser.add_argument(
        "--duration", type=float, help="simulated seconds per experiment (overrides the settings)"
    )
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="SLUG",
        help="experiment slugs, e.g. exp1 exp5_damped (overrides the settings)",
    )
    parser.add_argument("--no-html", action="store_true", help="skip the Meshcat replays")
    parser.add_argument(
        "--svg",
        help="where to write the block diagram (default <out>/pcc_step_response.svg; '' to skip)",
    )
    args = parser.parse_args(argv)
    settings = select_settings(parser, args)
    svg = os.path.join(args.out, "pcc_step_response.svg") if args.svg is None else args.svg

    os.makedirs(args.out, exist_ok=True)
    if svg:
        from continuum_drake.visualization import save_diagram_svg

        try:
            save_diagram_svg(
                study_diagram(settings), svg, max_depth=2
            )  # the torque source and plant inside
        except RuntimeError as e:
            print(f"block diagram skipped: {e}", file=sys.stderr)
    config = settings.simulator
    print(
        f"integrator: {config.integration_scheme}, accuracy {config.accuracy:g}, "
        f"max step {config.max_step_size:g} s",
        file=sys.stderr,
    )
    runs = run_pcc_step_study(
        settings,
        progress=lambda m: print(m, file=sys.stderr, flush=True),
        simulation_progress=ProgressPrinter,
    )
    meshcat = None if args.no_html else offline_meshcat()
    for run in runs:
        base = os.path.join(args.out, run.experiment.slug)
        plot_joints(run.experiment, run.model, run.times, run.q, base + "_joints.png")
        plot_backbone(run.experiment, run.model, run.times, run.q, base + "_backbone.png")
        write_text_atomic(base + "_steady_state.csv", steady_state_csv(run))
        if meshcat is not None:
            record_pcc_replay(meshcat, run.model, run.times, run.q, base + ".html")
    finish_run(args.out, settings.quick, argv if argv is not None else sys.argv[1:], settings)

    print(
        f"{'experiment':<12} {'name':<30} {'RTF [x]':>8} {'|E+G-tau| [N m]':>16}  "
        "final section bends (u, v) [rad]"
    )
    for run in runs:
        bend_text = "  ".join(f"({u:+.3f}, {v:+.3f})" for u, v in run.final_bends())
        print(
            f"{run.experiment.slug:<12} {run.experiment.name:<30} "
            f"{run.stats['real_time_factor']:8.1f} {run.max_residual:16.1e}  {bend_text}"
        )
    print(
        f"wrote {len(runs)} experiments under {args.out}"
        + ("" if not svg else f" (block diagram {svg})")
    )


if __name__ == "__main__":
    main()
